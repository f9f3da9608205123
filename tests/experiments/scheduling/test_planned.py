"""scheduling.sky, planned and run on the tables a simulation binds to its names."""

from __future__ import annotations

import numpy as np
import pytest

from skyquery.engine.context import BatchContext, MemoryContext
from skyquery.engine.dataframes import Detections, Footprints, Matrix
from skyquery.errors import ParamError
from skyquery.experiments.scheduling.planned import BOUND, BoundProgram, scheduling_plan
from skyquery.geo.grid import Grid

GRID = Grid((0.0, 0.0), 512.0, (1, 2))
OUTPUTS = ("capacities", "open", "total")


def _ctx() -> BatchContext:
    mem = MemoryContext.from_tables(Detections.empty(), Footprints.empty(), bounds_m=GRID.bounds_m)
    return BatchContext(mem, (), (), now_t=0.0, start_t=0.0)


def _rows(values: list[float], grid: Grid = GRID) -> Matrix:
    """Cell 0 at t = 0 and 10, cell 1 at t = 5."""
    i = np.zeros(3, np.int64)
    j = np.array([0, 0, 1], np.int64)
    return Matrix(grid, i, j, np.array([0.0, 10.0, 5.0]), np.array(values))


def test_plan_binds_counts_and_new_above_the_program_lines() -> None:
    """The project's nodes below `counts` and `new` are the paper's four lines."""
    plan = scheduling_plan(512.0)
    assert {*BOUND, *OUTPUTS} <= set(plan.names)
    ops = [plan.nodes[plan.names[n].node].op for n in ("counts", "new", *OUTPUTS)]
    assert ops == ["ToMatrix", "ToMatrix", "Aggregate", "Arithmetic", "Aggregate"]
    assert plan.type_of(plan.names["counts"]).cell_m == 512.0


def test_bound_observations_give_the_programs_known_answers() -> None:
    """capacities = max count, open = count > capacity/2, total = sum of new cars."""
    program = BoundProgram(scheduling_plan(512.0), BOUND, OUTPUTS)
    out = program.run(_ctx(), {"counts": _rows([4, 2, 6]), "new": _rows([4, 1, 6])}, OUTPUTS)
    assert all(isinstance(v, Matrix) for v in out.values())
    dense = {
        k: v.to_dense(fill=np.nan).reshape(-1).tolist()
        for k, v in out.items()
        if isinstance(v, Matrix)
    }
    assert dense["capacities"] == [4.0, 6.0]
    assert dense["total"] == [5.0, 6.0]
    open_ = out["open"]
    assert isinstance(open_, Matrix)
    got = sorted(zip(open_.cell_id.tolist(), open_.t.tolist(), open_.value.tolist(), strict=True))
    assert got == [(0, 0.0, 1.0), (0, 10.0, 0.0), (1, 5.0, 1.0)]


def test_a_further_binding_replaces_its_line() -> None:
    """Bound `capacities` is used as it is: `open` compares with half of it."""
    program = BoundProgram(scheduling_plan(512.0), BOUND, OUTPUTS)
    cap = Matrix(
        GRID,
        np.zeros(2, np.int64),
        np.arange(2),
        np.full(2, np.nan),
        np.array([10.0, 10.0]),
        static=True,
    )
    bound = {"counts": _rows([4, 6, 6]), "new": _rows([0, 0, 0]), "capacities": cap}
    open_ = program.run(_ctx(), bound, ("open",))["open"]
    assert isinstance(open_, Matrix) and sorted(open_.value.tolist()) == [0.0, 1.0, 1.0]


def test_bad_bindings_are_refused() -> None:
    """A wrong grid, a missing binding, an unknown name or a video-fed output: ParamError."""
    plan = scheduling_plan(512.0)
    program = BoundProgram(plan, BOUND, OUTPUTS)
    rows = _rows([1, 1, 1])
    coarse = _rows([1, 1, 1], Grid((0.0, 0.0), 64.0, (1, 2)))
    with pytest.raises(
        ParamError, match="expected 'counts' to be bound to a Matrix, got a Matrix of 64 m"
    ):
        program.run(_ctx(), {"counts": coarse, "new": rows}, OUTPUTS)
    with pytest.raises(ParamError, match=r"expected tables bound to \['new'\]"):
        program.run(_ctx(), {"counts": rows}, OUTPUTS)
    with pytest.raises(ParamError, match="expected a program name to bind, got 'nope'"):
        program.run(_ctx(), {"counts": rows, "new": rows, "nope": rows}, OUTPUTS)
    with pytest.raises(ParamError, match="expected 'spots' to be computable"):
        BoundProgram(plan, BOUND, ("spots",))
    with pytest.raises(ParamError, match=r"expected the program to define \['nope'\]"):
        BoundProgram(plan, BOUND, ("nope",))
