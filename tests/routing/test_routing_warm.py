"""Warm starts: solve(initial=...) maps, cuts and hands the previous plan to each back end."""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np
import pytest

from skyquery.errors import ParamError, RoutingError
from skyquery.routing import Cells, Drone, RoutingProblem, plan_cell_ids, solve
from skyquery.routing.solve import warm_routes

pyvrp_mod = importlib.import_module("skyquery.routing.solve_pyvrp")


def _line_problem(battery_s: float = 70.0) -> RoutingProblem:
    """Cells with ids 10, 11, 12 at x = 10, 20, 30 m, prizes 1, 1, 5; 1 m/s.

    With 70 s the optimum is all three (out to 30 m and back: 60 s, prize 7).
    """
    cells = Cells.from_columns(
        ids=[10, 11, 12], x_m=[10.0, 20.0, 30.0], y_m=[0.0, 0.0, 0.0], prize=[1, 1, 5]
    )
    return RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, battery_s, 1.0),), cells)


def test_warm_routes_drops_gone_cells_and_cuts_to_the_battery() -> None:
    """Unknown and duplicate ids go; a route over the battery loses its cheapest cells."""
    p = _line_problem()
    cand = np.arange(3)
    assert warm_routes(p, cand, [[12, 77, 11, 12, 10]]) == [[2, 1, 0]]
    # 40 s: the route is 60 s. Dropping 10 or 11 saves nothing (the drone still flies to
    # 30 m); dropping 12 (prize 5) saves 20 s, the least prize per second saved that
    # shortens the route, and 0 -> 10 -> 20 -> 0 (40 s) fits.
    tight = _line_problem(40.0)
    assert warm_routes(tight, cand, [[10, 11, 12]]) == [[0, 1]]


def test_warm_routes_skips_cells_that_are_not_candidates() -> None:
    """Positions are among the candidates: a claimed cell is absent, the others shift."""
    base = _line_problem()
    p = RoutingProblem(base.depot_xy_m, base.drones, base.cells, claimed_ids=(11,))
    cand = np.array([0, 2])  # what candidate_cells keeps
    assert warm_routes(p, cand, [[10, 11, 12]]) == [[0, 1]]


@pytest.mark.parametrize(
    ("initial", "match"),
    [
        ([], r"one route \(a list of cell ids\) per drone, 1 in all, got 0 routes$"),
        ([[10], [11]], r"per drone, 1 in all, got 2 routes$"),
        ("10", r"per drone, 1 in all, got '10'$"),
        ([[10, 1.5]], r"warm start of drone 'd' to be a list of cell ids \(integers\), got"),
        ([[True]], r"warm start of drone 'd' to be a list of cell ids"),
    ],
)
def test_bad_warm_start_is_one_line(initial: Any, match: str) -> None:
    """A warm start without one list of integer ids per drone is a RoutingError."""
    with pytest.raises(RoutingError, match=match):
        solve(_line_problem(), "pyvrp", 0.1, initial=initial)


def test_plan_cell_ids_round_trips_into_the_next_round() -> None:
    """The ids of a plan, given back as the warm start, keep the optimum (prize 7)."""
    p = _line_problem()
    plan = solve(p, "pyvrp", 0.2, max_iterations=50)
    assert plan.score == 7.0
    ids = plan_cell_ids(p, plan)
    assert sorted(ids[0]) == [10, 11, 12]
    for solver in ("pyvrp", "ortools", "best"):
        again = solve(p, solver, 0.3, initial=ids)
        assert again.score == 7.0, solver


def test_pyvrp_gets_the_warm_start_as_its_initial_solution(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """PyVRP's solve receives the start's clients (client index = position) in order."""
    seen: list[list[list[int]]] = []
    real = pyvrp_mod.pyvrp_solve

    def spy(data: Any, **kw: Any) -> Any:
        start = kw["initial_solution"]
        seen.append(
            [[int(a.idx) for a in r if a.is_client()] for r in start.routes()] if start else []
        )
        return real(data, **kw)

    monkeypatch.setattr(pyvrp_mod, "pyvrp_solve", spy)
    p = _line_problem()
    plan = solve(p, "pyvrp", 1.0, max_iterations=1, initial=[[11, 12, 10]])
    # Ids 11, 12, 10 are candidate positions 1, 2, 0.
    assert seen == [[[1, 2, 0]]]
    assert plan.score == 7.0
    solve(p, "pyvrp", 1.0, max_iterations=1)
    assert seen[-1] == []


def test_a_warm_start_that_is_all_gone_is_a_cold_start(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """When no cell of the start is left, the back end starts cold (initial None)."""
    seen: list[Any] = []
    real = pyvrp_mod.pyvrp_solve

    def spy(data: Any, **kw: Any) -> Any:
        seen.append(kw["initial_solution"])
        return real(data, **kw)

    monkeypatch.setattr(pyvrp_mod, "pyvrp_solve", spy)
    plan = solve(_line_problem(), "pyvrp", 1.0, max_iterations=20, initial=[[98, 99]])
    assert seen == [None] and plan.score == 7.0


def test_two_drones_warm_start_keeps_each_drone_its_route() -> None:
    """Two drones with a 30 s battery each: started from the split optimum, both keep it.

    Cells at x = +10 (prize 2) and x = -10 (prize 3) m, 1 m/s: each drone reaches one
    cell and back in 20 s; both together (40 s) do not fit one drone.
    """
    cells = Cells.from_columns(ids=[1, 2], x_m=[10.0, -10.0], y_m=[0.0, 0.0], prize=[2, 3])
    drones = (Drone("a", 0.0, 0.0, 30.0, 1.0), Drone("b", 0.0, 0.0, 30.0, 1.0))
    p = RoutingProblem((0.0, 0.0), drones, cells)
    for solver in ("pyvrp", "ortools"):
        plan = solve(p, solver, 0.3, initial=[[2], [1]])
        assert plan.score == 5.0, solver
        assert sorted(plan_cell_ids(p, plan)) == [[1], [2]], solver


def test_history_length_reaches_pyvrp(monkeypatch: pytest.MonkeyPatch) -> None:
    """history_length sets PyVRP's late-acceptance history; None keeps its default, 300."""
    seen: list[int] = []
    real = pyvrp_mod.pyvrp_solve

    def spy(data: Any, **kw: Any) -> Any:
        seen.append(kw["params"].ils.history_length)
        return real(data, **kw)

    monkeypatch.setattr(pyvrp_mod, "pyvrp_solve", spy)
    p = _line_problem()
    assert solve(p, "pyvrp", 1.0, max_iterations=20, history_length=30).score == 7.0
    assert solve(p, "pyvrp", 1.0, max_iterations=20).score == 7.0
    assert seen == [30, 300]


@pytest.mark.parametrize(
    ("solver", "history", "match"),
    [
        ("pyvrp", 0, r"history_length must be an integer >= 1 or None, got 0$"),
        ("pyvrp", 2.5, r"history_length must be an integer >= 1 or None, got 2.5$"),
        ("ortools", 30, r"history_length applies to the pyvrp and best solvers only, got solver"),
    ],
)
def test_bad_history_length_is_one_line(solver: str, history: Any, match: str) -> None:
    """A history that is not a positive integer, or one for OR-Tools, is a ParamError."""
    with pytest.raises(ParamError, match=match):
        solve(_line_problem(), solver, 0.1, history_length=history)
