"""The OR-Tools back end: the scaled GLS coefficient and the warm start from given routes."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from skyquery.routing import Cells, Drone, RoutingProblem
from skyquery.routing.solve_ortools import GLS_LAMBDA_REL, gls_lambda, solve_ortools

solve_mod = importlib.import_module("skyquery.routing.solve")


def _line_problem() -> RoutingProblem:
    """Cells at x = 10, 20, 30 m with prizes 1, 1, 5; 70 s of battery at 1 m/s."""
    cells = Cells.from_columns(x_m=[10.0, 20.0, 30.0], y_m=[0.0, 0.0, 0.0], prize=[1, 1, 5])
    return RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, 70.0, 1.0),), cells)


def test_gls_lambda_is_prize_over_arc_cost() -> None:
    """lambda = GLS_LAMBDA_REL * mean prize weight / mean positive arc cost."""
    p = _line_problem()
    sp = solve_mod.scale(p, np.arange(3))
    expected = GLS_LAMBDA_REL * sp.prize.mean() / sp.cost[sp.cost > 0].mean()
    assert gls_lambda(sp) == pytest.approx(expected)
    # By hand: prizes 1, 1, 5 units of 100001 (mean 233335.67); 70 m of battery gives
    # 1e5 / 70 cost units per metre, so legs of 10, 20, 30 m cost 14285, 28571, 42857
    # and the 18 positive arcs average 457134 / 18 = 25396.33.
    assert sp.prize.tolist() == [solve_mod.PRIZE_UNIT * v for v in (1, 1, 5)]
    assert gls_lambda(sp) == pytest.approx(GLS_LAMBDA_REL * (7 * 100001 / 3) / (457134 / 18))


def test_warm_start_keeps_an_optimal_start() -> None:
    """Started from the optimal route 0-1-2 (60 s, prize 7), OR-Tools returns prize 7."""
    p = _line_problem()
    sp = solve_mod.scale(p, np.arange(3))
    routes = solve_ortools(sp, 0.2, initial=[[0, 1, 2]])
    assert sorted(routes[0]) == [0, 1, 2]


def test_best_chains_pyvrp_into_ortools() -> None:
    """solver="best" reaches the optimum 7 and labels the plan with the winning back end."""
    plan = solve_mod.solve(_line_problem(), "best", 0.4)
    assert plan.score == 7.0 and plan.solver in ("ortools", "pyvrp")
