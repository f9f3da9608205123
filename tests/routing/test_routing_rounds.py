"""routing.rounds (the candidate cut, the next round) and routing.bounds (the knapsack bound)."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.routing import Cells, Drone, RoutingProblem
from skyquery.routing.bounds import knapsack_bound
from skyquery.routing.rounds import MoveParams, moved, top_cells


def _grid_problem(battery_s: float, seed: int = 0) -> RoutingProblem:
    """A 4 x 4 grid of 10 m cells beside the depot, 1 m/s, 2 s dwell, seeded prizes."""
    rng = np.random.default_rng(seed)
    ii, jj = np.meshgrid(np.arange(4), np.arange(4))
    cells = Cells.from_columns(
        ids=np.arange(100, 116),
        x_m=10.0 * (ii.ravel() + 1),
        y_m=10.0 * jj.ravel(),
        prize=rng.integers(1, 10, 16),
        dwell_s=2.0,
    )
    return RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, battery_s, 1.0),), cells)


def _brute_optimum(problem: RoutingProblem, max_cells: int) -> float:
    """The best prize over every ordered route of at most ``max_cells`` cells."""
    best = 0.0
    n = len(problem.cells)
    for m in range(1, max_cells + 1):
        for route in itertools.permutations(range(n), m):
            if problem.route_duration_s(0, list(route)) <= problem.drones[0].battery_s:
                best = max(best, float(problem.cells.prize[list(route)].sum()))
    return best


def test_top_cells_keeps_the_largest_prizes_in_cell_order() -> None:
    """The 2 largest of prizes 2, 5, 2, 7 are cells 1 and 3; claimed cells cut away go."""
    cells = Cells.from_columns(
        ids=[4, 5, 6, 7], x_m=[1, 2, 3, 4], y_m=[0, 0, 0, 0], prize=[2, 5, 2, 7]
    )
    p = RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, 9.0, 1.0),), cells, claimed_ids=(4, 7))
    q = top_cells(p, 2)
    assert q.cells.ids.tolist() == [5, 7] and q.claimed_ids == (7,)
    assert top_cells(p, 10).cells.ids.tolist() == [4, 5, 6, 7]
    with pytest.raises(ParamError, match=r"n must be an integer >= 1, got 0$"):
        top_cells(p, 0)


def test_moved_is_seeded_and_claims_the_given_share() -> None:
    """Same seed, same round; 10 % of 16 free cells (2) are claimed; prizes stay > 0."""
    p = _grid_problem(60.0)
    a, b = moved(p, 3), moved(p, 3)
    assert np.array_equal(a.cells.prize, b.cells.prize) and a.claimed_ids == b.claimed_ids
    assert len(a.claimed_ids) == 2 and set(a.claimed_ids) <= set(p.cells.ids.tolist())
    assert not np.array_equal(moved(p, 4).cells.prize, a.cells.prize)
    assert (a.cells.prize > 0).all()
    # sigma 0 keeps the prizes exactly; the positions and dwell never move.
    same = moved(p, 3, MoveParams(prize_sigma=0.0))
    assert np.array_equal(same.cells.prize, p.cells.prize)
    assert np.array_equal(same.cells.xy_m, p.cells.xy_m)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"prize_sigma": -0.1}, r"prize_sigma must be a finite number >= 0, got -0.1$"),
        ({"claimed_fraction": 1.0}, r"claimed_fraction must be a number in \[0, 1\), got 1.0$"),
    ],
)
def test_bad_move_params_are_one_line(kw: dict[str, Any], match: str) -> None:
    """Move settings out of range are a ParamError."""
    with pytest.raises(ParamError, match=match):
        MoveParams(**kw)


def test_knapsack_bound_on_a_line_by_hand() -> None:
    """Cells at 10, 20, 30 m (prizes 1, 1, 5), 1 m/s, no dwell, drone at the depot.

    Nearest two other nodes: cell 10 -> start, depot (10 + 10) / 2 = 10 s; cell 20 ->
    cells 10 and 30, 10 s; cell 30 -> cell 20 and (start, depot, cell 10: 20 m), 15 s.
    The drone costs (10 + 10) / 2 = 10 s besides. With 60 s the budget is 50 s: all three
    (35 s) fit, bound 7 = the optimum. With 45 s cell 30 is out of reach (60 s alone), so
    cell 20's nearest are cell 10 and the depot: (10 + 20) / 2 = 15 s; 10 + 15 <= 35 s,
    bound 2 (= the optimum, 0 -> 10 -> 20 -> 0 in 40 s). With 30 s only cell 10 is
    reachable: bound 1.
    """
    cells = Cells.from_columns(x_m=[10.0, 20.0, 30.0], y_m=[0.0, 0.0, 0.0], prize=[1, 1, 5])
    for battery_s, bound in ((60.0, 7.0), (45.0, 2.0), (30.0, 1.0)):
        p = RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, battery_s, 1.0),), cells)
        assert knapsack_bound(p) == pytest.approx(bound, rel=1e-8)


@pytest.mark.parametrize("battery_s", [25.0, 45.0, 70.0])
def test_knapsack_bound_is_above_the_brute_force_optimum(battery_s: float) -> None:
    """On a seeded grid the bound is never below the optimum over all short routes."""
    p = _grid_problem(battery_s, seed=int(battery_s))
    # Each cell costs at least 10 m of flight plus 2 s, so 70 s fits at most 5 cells.
    opt = _brute_optimum(top_cells(p, 9), max_cells=5)
    assert knapsack_bound(top_cells(p, 9)) >= opt - 1e-9


def test_knapsack_bound_is_zero_without_drones_or_reachable_cells() -> None:
    """No drones, or every cell out of reach: nothing to collect."""
    cells = Cells.from_columns(x_m=[100.0], y_m=[0.0], prize=[3.0])
    far = RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, 50.0, 1.0),), cells)
    assert knapsack_bound(far) == 0.0
    assert knapsack_bound(RoutingProblem((0.0, 0.0), (), cells)) == 0.0
