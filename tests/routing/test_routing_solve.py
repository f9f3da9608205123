"""solve(): brute-force optima, drones in the air, claimed cells, repair, battery property."""

from __future__ import annotations

import importlib
import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skyquery.errors import ParamError, RoutingError
from skyquery.routing import Cells, Drone, RoutingProblem, solve
from skyquery.routing.scaled import PRIZE_UNIT, scale

solve_mod = importlib.import_module("skyquery.routing.solve")


def _best_single(problem: RoutingProblem, drone: int, cells: tuple[int, ...]) -> bool:
    """Whether some order of ``cells`` fits drone ``drone``'s battery."""
    limit = problem.drones[drone].battery_s * (1 + 1e-9)
    return any(
        problem.route_duration_s(drone, list(order)) <= limit
        for order in itertools.permutations(cells)
    )


def brute_force(problem: RoutingProblem) -> float:
    """Optimal score by enumerating every assignment of cells to drones (or none)."""
    n, k = len(problem.cells), len(problem.drones)
    best = 0.0
    for assign in itertools.product(range(k + 1), repeat=n):
        groups = [tuple(c for c in range(n) if assign[c] == v) for v in range(k)]
        score = float(sum(problem.cells.prize[list(g)].sum() for g in groups))
        if score <= best:
            continue
        if all(_best_single(problem, v, g) for v, g in enumerate(groups)):
            best = score
    return best


def random_problem(seed: int, n: int, k: int, metric: str = "euclidean") -> RoutingProblem:
    rng = np.random.default_rng(seed)
    cells = Cells.from_columns(
        x_m=rng.uniform(-100, 100, n),
        y_m=rng.uniform(-100, 100, n),
        prize=rng.integers(1, 10, n).astype(float),
        dwell_s=rng.uniform(0, 5, n),
    )
    drones = tuple(
        Drone(
            f"d{i}",
            *map(float, rng.uniform(-50, 50, 2)),
            battery_s=float(rng.uniform(120, 220)),
            speed_mps=float(rng.uniform(1.0, 2.0)),
        )
        for i in range(k)
    )
    return RoutingProblem((0.0, 0.0), drones, cells, metric=metric)


CASES = [
    (11, 7, 1, "euclidean"),
    (13, 6, 1, "manhattan"),
    (11, 5, 2, "euclidean"),
    (13, 5, 2, "manhattan"),
]


@pytest.mark.parametrize(("seed", "n", "k", "metric"), CASES)
@pytest.mark.parametrize("solver", ["ortools", "pyvrp"])
def test_matches_brute_force_optimum(seed: int, n: int, k: int, metric: str, solver: str) -> None:
    """Both solvers reach the optimum found by enumerating all subsets and orders."""
    problem = random_problem(seed, n, k, metric)
    optimum = brute_force(problem)
    assert 0 < optimum < problem.cells.prize.sum()  # the battery binds: a real choice
    assert solve(problem, solver, 0.2).score == optimum


def test_hand_computed_two_cell_choice() -> None:
    """Battery 25 s at 1 m/s: the 10 m cell (round trip 20 s) fits, the 30 m one does not."""
    problem = RoutingProblem(
        (0.0, 0.0),
        (Drone("d", 0.0, 0.0, 25.0, 1.0),),
        Cells.from_columns(x_m=[10.0, 0.0], y_m=[0.0, 30.0], prize=[1.0, 5.0]),
    )
    plan = solve(problem, "ortools", 0.1)
    assert plan.routes[0].cells.tolist() == [0]
    assert (plan.score, plan.routes[0].duration_s) == (1.0, 20.0)


@pytest.mark.parametrize("solver", ["ortools", "pyvrp"])
def test_drone_in_the_air_starts_away_from_the_depot(solver: str) -> None:
    """A drone at (100, 0) with 110 s can take the cell on its way home but not the far one."""
    problem = RoutingProblem(
        (0.0, 0.0),
        (Drone("air", 100.0, 0.0, 110.0, 1.0),),
        Cells.from_columns(x_m=[50.0, -30.0, 100.0], y_m=[3.0, 0.0, 40.0], prize=[2.0, 9.0, 1.0]),
    )
    # via (50,3): 50.09 + 50.09 = 100.18 s; via (-30,0): 130 s; via (100,40): 40 + 107.7 s.
    plan = solve(problem, solver, 0.1)
    assert plan.routes[0].cells.tolist() == [0]
    assert plan.routes[0].duration_s == pytest.approx(2 * math.hypot(50, 3))


@pytest.mark.parametrize("solver", ["ortools", "pyvrp"])
def test_claimed_cells_are_not_duplicated(solver: str) -> None:
    """A cell on a flying drone's route is left out, even though it is the best one."""
    cells = Cells.from_columns(
        ids=[7, 8, 9], x_m=[10.0, -10.0, 0.0], y_m=[0.0, 0.0, 10.0], prize=[100.0, 1.0, 2.0]
    )
    drones = (Drone("idle", 0.0, 0.0, 21.0, 1.0),)  # one round trip of 20 s fits
    free = solve(RoutingProblem((0.0, 0.0), drones, cells), solver, 0.1)
    assert cells.ids[free.routes[0].cells].tolist() == [7]
    plan = solve(RoutingProblem((0.0, 0.0), drones, cells, claimed_ids=(7,)), solver, 0.1)
    assert cells.ids[plan.routes[0].cells].tolist() == [9]
    assert plan.score == 2.0


def test_repair_drops_cells_until_the_battery_holds() -> None:
    """A route over the battery loses the cell with the least prize per second saved."""
    problem = RoutingProblem(
        (0.0, 0.0),
        (Drone("d", 0.0, 0.0, 40.0, 1.0),),
        Cells.from_columns(x_m=[10.0, 10.0, 0.0], y_m=[0.0, 10.0, 10.0], prize=[5.0, 1.0, 5.0]),
    )
    assert problem.route_duration_s(0, [0, 1, 2]) == 40.0
    route, dropped = solve_mod.repair(problem, 0, [0, 2, 1])  # 10 + 14.14 + 10 + 14.14
    # Each drop saves 14.14 s; cell 1 loses only 1 of prize, so it goes; 34.14 s remain.
    assert (route, dropped) == ([0, 2], 1)
    assert problem.route_duration_s(0, route) == pytest.approx(20 + math.sqrt(200))
    assert solve_mod.repair(problem, 0, [0, 1, 2]) == ([0, 1, 2], 0)


def test_positive_prizes_never_round_to_zero() -> None:
    """Prizes 1e-9 beside 1e6 still scale to at least one step, so they stay worth visiting."""
    problem = RoutingProblem(
        (0.0, 0.0),
        (Drone("d", 0.0, 0.0, 1000.0, 1.0),),
        Cells.from_columns(x_m=[1.0, 2.0], y_m=[0.0, 0.0], prize=[1e-9, 1e6]),
    )
    sp = scale(problem, np.arange(2))
    assert sp.prize.min() >= PRIZE_UNIT
    assert solve(problem, "pyvrp", 0.1).score == 1e6 + 1e-9


def _problem(**kw: object) -> RoutingProblem:
    args: dict[str, object] = {
        "depot_xy_m": (0.0, 0.0),
        "drones": (Drone("d", 0.0, 0.0, 100.0, 1.0),),
        "cells": Cells.from_columns(x_m=[10.0], y_m=[0.0], prize=[1.0]),
    }
    args.update(kw)
    return RoutingProblem(**args)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("build", "reason"),
    [
        (lambda: _problem(cells=Cells.empty()), "the problem has no cells"),
        (lambda: _problem(drones=()), "there are no drones to route"),
        (lambda: _problem(drones=(Drone("d", 0.0, 0.0, 19.0, 1.0),)), "within any drone's battery"),
        (lambda: _problem(claimed_ids=(0,)), "already on a flying drone's route"),
        (
            lambda: _problem(cells=Cells.from_columns(x_m=[1.0], y_m=[0.0], prize=[0.0])),
            "no unclaimed cell has a positive prize",
        ),
    ],
)
def test_degenerate_inputs_give_an_empty_plan_with_reason(build, reason: str) -> None:  # type: ignore[no-untyped-def]
    """No cells, no drones, nothing reachable, all claimed or zero prizes: empty plan + reason."""
    plan = solve(build(), "ortools", 0.1)
    assert plan.is_empty() and plan.score == 0
    assert reason in (plan.reason or "")


@pytest.mark.parametrize(
    ("build", "error", "match"),
    [
        (
            lambda: Cells.from_columns(x_m=[1.0], y_m=[0.0], prize=[-1.0]),
            RoutingError,
            r"cell prize must be >= 0, got -1.0 for cell id 0",
        ),
        (
            lambda: Cells.from_columns(x_m=[math.nan], y_m=[0.0], prize=[1.0]),
            RoutingError,
            r"cell x_m must be finite, got nan",
        ),
        (
            lambda: Cells.from_columns(x_m=[1.0], y_m=[0.0], prize=[1.0], dwell_s=[-2.0]),
            RoutingError,
            r"cell dwell_s must be >= 0",
        ),
        (
            lambda: Cells.from_columns(ids=[3, 3], x_m=[1.0, 2.0], y_m=[0.0, 0.0], prize=[1, 1]),
            RoutingError,
            r"cell ids must be unique, got id 3 twice",
        ),
        (
            lambda: Drone("d", 0.0, 0.0, math.nan, 1.0),
            RoutingError,
            r"drone 'd' battery_s must be a finite number",
        ),
        (lambda: Drone("d", 0.0, 0.0, 10.0, 0.0), RoutingError, r"speed_mps must be > 0"),
        (lambda: Drone("d", 0.0, 0.0, -1.0, 1.0), RoutingError, r"battery_s must be >= 0"),
        (
            lambda: _problem(depot_xy_m=(math.inf, 0.0)),
            RoutingError,
            r"depot x_m must be a finite number, got inf",
        ),
        (lambda: _problem(metric="chebyshev"), RoutingError, r"metric must be one of"),
        (lambda: _problem(claimed_ids=(5,)), RoutingError, r"claimed cell id 5 is not among"),
        (lambda: solve(_problem(), "gurobi"), ParamError, r"solver must be one of"),
        (
            lambda: solve(_problem(), "pyvrp", 0.0),
            ParamError,
            r"time_limit_s must be in \(0, 86400\] seconds",
        ),
        (
            lambda: solve(_problem(), "pyvrp", seed=True),
            ParamError,
            r"seed must be a non-negative integer, got True",
        ),
        (
            lambda: solve(_problem(), "pyvrp", max_iterations=0),
            ParamError,
            r"max_iterations must be an integer >= 1 or None, got 0",
        ),
        (
            lambda: solve(_problem(), "ortools", max_iterations=50),
            ParamError,
            r"max_iterations applies to the pyvrp solver only, got solver 'ortools'",
        ),
        (
            lambda: solve(_problem(drones=(Drone("far", 500.0, 0.0, 100.0, 1.0),))),
            RoutingError,
            r"drone 'far' needs 500 s to reach the depot but has 100 s",
        ),
    ],
)
def test_invalid_inputs_raise(build, error: type[Exception], match: str) -> None:  # type: ignore[no-untyped-def]
    """Bad prizes, NaNs, bad drones, bad solver settings and stranded drones are clear errors."""
    with pytest.raises(error, match=match):
        build()


@settings(
    max_examples=8, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 25),
    k=st.integers(1, 3),
    manhattan=st.booleans(),
    solver=st.sampled_from(["ortools", "pyvrp"]),
)
def test_routes_never_exceed_the_battery(
    seed: int, n: int, k: int, manhattan: bool, solver: str
) -> None:
    """On random problems every route fits its battery in float64 and no cell is visited twice."""
    problem = random_problem(seed, n, k, "manhattan" if manhattan else "euclidean")
    plan = solve(problem, solver, 0.1)
    visited = np.concatenate([r.cells for r in plan.routes])
    assert len(np.unique(visited)) == len(visited)
    for r in plan.routes:
        assert r.duration_s == pytest.approx(problem.route_duration_s(r.drone, r.cells))
        assert r.duration_s <= problem.drones[r.drone].battery_s * (1 + 1e-9)
    assert plan.score == pytest.approx(problem.cells.prize[visited].sum())


def test_iteration_budget_is_reproducible_and_reaches_the_optimum() -> None:
    """With max_iterations the same seed gives the same plan, at the brute-force optimum."""
    problem = random_problem(11, 9, 2)
    opt = brute_force(problem)
    plans = [solve(problem, "pyvrp", 30.0, seed=3, max_iterations=300) for _ in range(2)]
    assert [r.cells.tolist() for r in plans[0].routes] == [
        r.cells.tolist() for r in plans[1].routes
    ]
    assert plans[0].score == pytest.approx(opt)
