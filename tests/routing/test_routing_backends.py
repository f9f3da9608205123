"""The back-end table: one row adds a back end that solve() and RouteParams accept."""

from __future__ import annotations

import importlib

import pytest

from skyquery.errors import ParamError
from skyquery.routing import SOLVERS, Cells, Drone, RouteParams, RoutingProblem, solve
from skyquery.routing.backends import BACKENDS, DEFAULT_SOLVER, BackendEntry, Routes
from skyquery.routing.backends import RouteParams as Params
from skyquery.routing.scaled import ScaledProblem

backends_mod = importlib.import_module("skyquery.routing.backends")


def _line_problem() -> RoutingProblem:
    """Cells at x = 10, 20, 30 m with prizes 1, 1, 5; 70 s of battery at 1 m/s."""
    cells = Cells.from_columns(x_m=[10.0, 20.0, 30.0], y_m=[0.0, 0.0, 0.0], prize=[1, 1, 5])
    return RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, 70.0, 1.0),), cells)


def test_solvers_are_the_table_in_order() -> None:
    """SOLVERS lists the table's names, "best" included, and RouteParams is the table's."""
    assert SOLVERS == tuple(BACKENDS) == ("ortools", "pyvrp", "best")
    assert RouteParams is Params
    assert all(entry.doc for entry in BACKENDS.values())


def test_one_default_back_end_everywhere() -> None:
    """solve(), RouteParams, `skyquery route --solver` and the scheduler share one default,
    PyVRP; with an iteration budget its plan does not depend on the time limit."""
    import inspect

    from typer.testing import CliRunner

    from skyquery.cli.app import app
    from skyquery.experiments.scheduling.sim import ScheduleParams

    assert DEFAULT_SOLVER == "pyvrp" in BACKENDS
    assert inspect.signature(solve).parameters["solver"].default == DEFAULT_SOLVER
    assert RouteParams().solver == DEFAULT_SOLVER
    assert ScheduleParams().solver == DEFAULT_SOLVER
    help_text = CliRunner().invoke(app, ["route", "--help"], terminal_width=200).output
    assert "[default: pyvrp]" in help_text
    p = _line_problem()
    a = solve(p, time_limit_s=5.0, max_iterations=50)
    b = solve(p, time_limit_s=60.0, max_iterations=50)
    assert a.solver == b.solver == "pyvrp"
    # 30 m out and home is 60 s of 70 s: the prize-5 cell with the prize-1 cells on the way.
    assert a.score == b.score == 7.0
    assert [r.cells.tolist() for r in a.routes] == [r.cells.tolist() for r in b.routes]


def test_a_fake_back_end_is_one_row(monkeypatch: pytest.MonkeyPatch) -> None:
    """A row added to the table is accepted by solve(), which gets its routes and label."""
    seen: list[tuple[int, float, int]] = []
    starts: list[Routes | None] = []

    def fake(
        scaled: ScaledProblem, params: Params, started_s: float, initial: Routes | None
    ) -> dict[str, Routes]:
        seen.append((scaled.n_cells, params.time_limit_s, params.seed))
        starts.append(initial)
        return {"fake": [[2, 0]]}  # 30 m out, back to 10 m, home: 60 s, prize 6

    monkeypatch.setitem(BACKENDS, "fake", BackendEntry(fake, "a test back end"))
    plan = solve(_line_problem(), "fake", 0.3, seed=4)
    assert seen == [(3, 0.3, 4)]
    assert plan.solver == "fake" and plan.score == 6.0
    assert plan.routes[0].cells.tolist() == [2, 0]
    assert plan.routes[0].duration_s == pytest.approx(60.0)
    assert starts == [None]


def test_the_back_end_gets_the_warm_start_as_candidate_positions(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A warm start of cell ids reaches the back end as positions among the candidates:
    the claimed cell and the unknown id are dropped, the rest keeps its order."""
    starts: list[Routes | None] = []

    def fake(
        scaled: ScaledProblem, params: Params, started_s: float, initial: Routes | None
    ) -> dict[str, Routes]:
        starts.append(initial)
        return {"fake": initial or [[]]}

    monkeypatch.setitem(BACKENDS, "fake", BackendEntry(fake, "a test back end"))
    base = _line_problem()  # cells 0, 1, 2 at 10, 20, 30 m; 70 s of battery
    problem = RoutingProblem(base.depot_xy_m, base.drones, base.cells, claimed_ids=(0,))
    plan = solve(problem, "fake", 0.1, initial=[[2, 99, 0, 1]])
    # Candidates are cells 1 and 2 (cell 0 is claimed): id 2 is position 1, id 1 position 0.
    assert starts == [[[1, 0]]]
    assert plan.routes[0].cells.tolist() == [2, 1] and plan.score == 6.0


def test_the_best_route_set_wins_and_ties_keep_the_first(monkeypatch: pytest.MonkeyPatch) -> None:
    """Of several route sets the highest float score wins; on a tie the first one does."""

    def two(
        scaled: ScaledProblem, params: Params, started_s: float, initial: Routes | None
    ) -> dict[str, Routes]:
        return {"low": [[0, 1]], "high": [[2]]}

    def tie(
        scaled: ScaledProblem, params: Params, started_s: float, initial: Routes | None
    ) -> dict[str, Routes]:
        return {"first": [[2]], "second": [[2]]}

    monkeypatch.setitem(BACKENDS, "two", BackendEntry(two, "two route sets"))
    monkeypatch.setitem(BACKENDS, "tie", BackendEntry(tie, "two equal route sets"))
    plan = solve(_line_problem(), "two", 0.1)
    assert (plan.solver, plan.score) == ("high", 5.0)
    assert solve(_line_problem(), "tie", 0.1).solver == "first"


def test_unknown_solver_message_lists_the_table(monkeypatch: pytest.MonkeyPatch) -> None:
    """The error for an unknown solver names exactly the table's back ends, in order."""
    with pytest.raises(ParamError, match=r"solver must be one of ortools, pyvrp, best, got 'x'$"):
        RouteParams("x")
    monkeypatch.setattr(backends_mod, "BACKENDS", {"only": BACKENDS["pyvrp"]})
    with pytest.raises(ParamError, match=r"solver must be one of only, got 'ortools'$"):
        RouteParams("ortools")
