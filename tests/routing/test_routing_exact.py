"""solve_exact(): proven optima on brute-forced problems and on the disputed TOP instances."""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.routing import Cells, Drone, RoutingProblem, read_instance

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _exact import ExactParams, solve_exact


def _fits(problem: RoutingProblem, drone: int, cells: tuple[int, ...]) -> bool:
    limit = problem.drones[drone].battery_s * (1 + 1e-9)
    return any(
        problem.route_duration_s(drone, list(order)) <= limit
        for order in itertools.permutations(cells)
    )


def _brute_force(problem: RoutingProblem) -> float:
    n, k = len(problem.cells), len(problem.drones)
    best = 0.0
    for assign in itertools.product(range(k + 1), repeat=n):
        groups = [tuple(c for c in range(n) if assign[c] == v) for v in range(k)]
        score = float(sum(problem.cells.prize[list(g)].sum() for g in groups))
        if score > best and all(_fits(problem, v, g) for v, g in enumerate(groups)):
            best = score
    return best


def _problem(seed: int, identical: bool) -> RoutingProblem:
    rng = np.random.default_rng(seed)
    cells = Cells.from_columns(
        x_m=rng.uniform(-100, 100, 6),
        y_m=rng.uniform(-100, 100, 6),
        prize=rng.integers(1, 10, 6).astype(float),
        dwell_s=rng.uniform(0, 5, 6),
    )
    if identical:
        drones = tuple(
            Drone(f"d{i}", 20.0, -10.0, battery_s=250.0, speed_mps=1.5) for i in range(2)
        )
    else:
        drones = (
            Drone("slow", 0.0, 0.0, battery_s=260.0, speed_mps=1.0),
            Drone("fast", 40.0, 30.0, battery_s=180.0, speed_mps=2.0),
        )
    return RoutingProblem((0.0, 0.0), drones, cells)


@pytest.mark.parametrize("identical", [True, False])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_matches_brute_force(seed: int, identical: bool) -> None:
    """The proven optimum equals full enumeration, for one group of drones or two."""
    problem = _problem(seed, identical)
    res = solve_exact(problem, time_limit_s=60)
    assert res.optimal
    assert res.plan.score == pytest.approx(_brute_force(problem))
    for r in res.plan.routes:
        assert r.duration_s <= problem.drones[r.drone].battery_s * (1 + 1e-9)
    visited = np.concatenate([r.cells for r in res.plan.routes])
    assert len(visited) == len(set(visited.tolist()))


def test_hand_computed_choice() -> None:
    """Battery 25 s at 1 m/s: the 10 m cell (round trip 20 s) fits, the 30 m one does not."""
    p = RoutingProblem(
        (0.0, 0.0),
        (Drone("d", 0.0, 0.0, 25.0, 1.0),),
        Cells.from_columns(x_m=[10.0, 0.0], y_m=[0.0, 30.0], prize=[1, 5]),
    )
    res = solve_exact(p, time_limit_s=10)
    assert (res.plan.score, res.optimal, res.bound) == (1.0, True, 1.0)
    assert res.plan.routes[0].cells.tolist() == [0]


def test_cells_on_the_depot_join_the_route() -> None:
    """Two zero-distance cells on the pad (a free cycle for the flow) end up on the route."""
    p = RoutingProblem(
        (0.0, 0.0),
        (Drone("d", 0.0, 0.0, 30.0, 1.0),),
        Cells.from_columns(x_m=[0.0, 0.0, 10.0], y_m=[0.0, 0.0, 0.0], prize=[2, 3, 4]),
    )
    res = solve_exact(p, time_limit_s=30)
    assert res.optimal and res.plan.score == 9.0
    assert sorted(res.plan.routes[0].cells.tolist()) == [0, 1, 2]


def test_empty_and_unreachable_plans_are_proven() -> None:
    """No drones, or nothing within the battery: a zero score that is trivially optimal."""
    cells = Cells.from_columns(x_m=[100.0], y_m=[0.0], prize=[1.0])
    none = solve_exact(RoutingProblem((0.0, 0.0), (), cells))
    assert (none.plan.score, none.optimal, none.plan.reason) == (
        0.0,
        True,
        "there are no drones to route",
    )
    far = solve_exact(RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, 50.0, 1.0),), cells))
    assert far.plan.score == 0.0 and far.optimal
    assert far.plan.reason == "no cell with a prize can be visited within any drone's battery"


@pytest.mark.parametrize(
    ("limit", "match"),
    [
        (0.0, "time_limit_s must be a finite number > 0, got 0.0"),
        (float("nan"), "time_limit_s must be a finite number > 0, got nan"),
    ],
)
def test_params_are_checked(limit: float, match: str) -> None:
    """A time limit that is not a positive finite number is rejected."""
    with pytest.raises(ParamError, match=match):
        ExactParams(time_limit_s=limit)


@pytest.mark.parametrize(
    ("path", "literature", "optimum"),
    [
        ("Set_21_234/p2.3.h.txt", 170.0, 165.0),
        ("Set_32_234/p1.3.h.txt", 75.0, 70.0),
    ],
)
def test_top_instances_below_their_literature_score(
    shared_data: Path, path: str, literature: float, optimum: float
) -> None:
    """p2.3.h is 165 (listed 170) and p1.3.h 70 (listed 75) with exact distances."""
    top = shared_data / "routing" / "chao_top"
    inst = read_instance(top / path)
    listed = dict(line.split() for line in (top / "best_known.txt").read_text().splitlines())
    assert float(listed[Path(path).name]) == literature
    problem = inst.to_problem()
    res = solve_exact(problem, time_limit_s=60)
    assert res.optimal and res.plan.score == optimum and res.bound == optimum
    assert max(r.duration_s for r in res.plan.routes) <= inst.tmax
