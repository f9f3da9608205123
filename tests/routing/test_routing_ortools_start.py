"""The OR-Tools back end: GLS coefficient, warm start, multi-start and the insertion pass."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from skyquery.routing import Cells, Drone, RoutingProblem
from skyquery.routing.scaled import PRIZE_UNIT, scale
from skyquery.routing.solve_ortools import (
    GLS_LAMBDA_REL,
    gls_lambda,
    insert_remaining,
    solve_ortools,
)

solve_mod = importlib.import_module("skyquery.routing.solve")
ortools_mod = importlib.import_module("skyquery.routing.solve_ortools")


def _line_problem() -> RoutingProblem:
    """Cells at x = 10, 20, 30 m with prizes 1, 1, 5; 70 s of battery at 1 m/s."""
    cells = Cells.from_columns(x_m=[10.0, 20.0, 30.0], y_m=[0.0, 0.0, 0.0], prize=[1, 1, 5])
    return RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, 70.0, 1.0),), cells)


def test_gls_lambda_is_prize_over_arc_cost() -> None:
    """lambda = GLS_LAMBDA_REL * mean prize weight / mean positive arc cost."""
    p = _line_problem()
    sp = scale(p, np.arange(3))
    expected = GLS_LAMBDA_REL * sp.prize.mean() / sp.cost[sp.cost > 0].mean()
    assert gls_lambda(sp) == pytest.approx(expected)
    # By hand: prizes 1, 1, 5 units of 100001 (mean 233335.67); 70 m of battery gives
    # 1e5 / 70 cost units per metre, so legs of 10, 20, 30 m cost 14285, 28571, 42857
    # and the 18 positive arcs average 457134 / 18 = 25396.33.
    assert sp.prize.tolist() == [PRIZE_UNIT * v for v in (1, 1, 5)]
    assert gls_lambda(sp) == pytest.approx(GLS_LAMBDA_REL * (7 * 100001 / 3) / (457134 / 18))


def test_warm_start_keeps_an_optimal_start() -> None:
    """Started from the optimal route 0-1-2 (60 s, prize 7), OR-Tools returns prize 7."""
    p = _line_problem()
    sp = scale(p, np.arange(3))
    routes = solve_ortools(sp, 0.2, initial=[[0, 1, 2]])
    assert sorted(routes[0]) == [0, 1, 2]


def test_best_chains_pyvrp_into_ortools() -> None:
    """solver="best" reaches the optimum 7 and labels the plan with the winning back end."""
    plan = solve_mod.solve(_line_problem(), "best", 0.4)
    assert plan.score == 7.0 and plan.solver in ("ortools", "pyvrp")


def _side_problem(battery_s: float) -> RoutingProblem:
    """Cell 0 at (30, 0) prize 5; cells 1 (0, 4) prize 1 and 2 (0, -4) prize 2; 1 m/s."""
    cells = Cells.from_columns(x_m=[30.0, 0.0, 0.0], y_m=[0.0, 4.0, -4.0], prize=[5, 1, 2])
    return RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, battery_s, 1.0),), cells)


def test_insert_remaining_takes_the_larger_prize_that_fits() -> None:
    """Route 0 (60 s) plus 66 s of battery: one side cell fits (+4.27 s), both do not."""
    # Either side cell adds 4 + hypot(30, 4) - 30 = 4.27 s; both add 8.54 s or more.
    sp = scale(_side_problem(66.0), np.arange(3))
    out = insert_remaining(sp, [[0]])
    assert sorted(out[0]) == [0, 2]  # cell 2 (prize 2) beats cell 1 (prize 1)
    sp_roomy = scale(_side_problem(70.0), np.arange(3))
    # 4 + 30.27 + 30.27 + 4 = 68.53 s: with 70 s both side cells go in, around cell 0.
    assert sorted(insert_remaining(sp_roomy, [[0]])[0]) == [0, 1, 2]


def test_insert_remaining_leaves_a_full_route_alone() -> None:
    """With 62 s no side cell fits next to the 60 s route, and the input list is not changed."""
    sp = scale(_side_problem(62.0), np.arange(3))
    routes = [[0]]
    assert insert_remaining(sp, routes) == [[0]]
    # From nothing the largest prize goes first (cell 0, 60 s); then nothing else fits.
    assert insert_remaining(sp, [[]]) == [[0]]
    assert routes == [[0]]


def test_multi_start_keeps_the_best_start(monkeypatch: pytest.MonkeyPatch) -> None:
    """Each strategy of STARTS runs once; the plan with the most prize (then least cost) wins."""
    sp = scale(_side_problem(66.0), np.arange(3))
    fake = {"A": [[1]], "B": [[0]], "C": [[2]]}
    seen: list[str] = []

    def search(sp_: object, strategy: str, limit_s: float, initial: object) -> list[list[int]]:
        seen.append(strategy)
        return fake[strategy]

    monkeypatch.setattr(ortools_mod, "STARTS", ("A", "B", "C"))
    monkeypatch.setattr(ortools_mod, "_search", search)
    monkeypatch.setattr(ortools_mod, "run_with_deadline", lambda fn, _s: fn())  # in-process
    routes = ortools_mod.solve_ortools(sp, 0.35)
    assert seen == ["A", "B", "C"]
    assert sorted(routes[0]) == [0, 2]  # "B" (prize 5), then the final insertion adds cell 2


def test_a_tiny_budget_runs_fewer_starts(monkeypatch: pytest.MonkeyPatch) -> None:
    """0.25 s at MIN_START_S = 0.1 s runs the first two of three starts, in order."""
    sp = scale(_side_problem(66.0), np.arange(3))
    seen: list[str] = []

    def search(sp_: object, strategy: str, limit_s: float, initial: object) -> list[list[int]]:
        seen.append(strategy)
        return [[]]

    monkeypatch.setattr(ortools_mod, "STARTS", ("A", "B", "C"))
    monkeypatch.setattr(ortools_mod, "_search", search)
    monkeypatch.setattr(ortools_mod, "run_with_deadline", lambda fn, _s: fn())  # in-process
    assert sorted(ortools_mod.solve_ortools(sp, 0.25)[0]) == [0, 2]  # all from the insertion
    assert seen == ["A", "B"]
