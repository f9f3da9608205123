"""An upper bound on the prize any plan can collect: a fractional knapsack over the cells.

On a route every visited cell is entered from one node and left to another, so the
route's flight is half the sum, over its cells, of the entering and leaving legs, plus
half of the first leg (from the start) and of the last (into the depot). The entering and
leaving legs of a cell go to two *different* nodes, so together they are at least the
distances to its two nearest other nodes (cells, drone starts, the depot). A cell
therefore costs at least ``w_c = dwell_c + (n1_c + n2_c) / (2 * speed)`` of battery, and
a drone at least ``K_v = (min_c d(start_v, c) + min_c d(c, depot)) / (2 * speed)``
besides. Each plan then satisfies ``sum of w_c over its cells <= sum_v (battery_v -
K_v)``, with ``w_c`` taken at the fastest drone, and the fractional knapsack over that
one constraint bounds its prize.

The bound is cheap (a sort) and valid for any number of drones. It is tight where a good
route hops between neighbouring cells, as on a city grid, and loose where the prizes lie
far apart.
"""

from __future__ import annotations

import numpy as np

from skyquery.routing.problem import BATTERY_RTOL, RoutingProblem
from skyquery.routing.solve import candidate_cells


def knapsack_bound(problem: RoutingProblem) -> float:
    """An upper bound on the score of any plan of ``problem`` (module docstring).

    Examples
    --------
    Two cells 10 m either side of the depot, where the drone stands, 1 m/s: a cell's two
    nearest other nodes are the start and the depot (10 m each), so it costs 10 s, and
    the drone (10 + 10) / 2 = 10 s besides. 40 s of battery bounds the prize at both cells
    (the route 0 -> 10 -> -10 -> 0 is indeed 40 s long); 25 s at the prize-3 cell and half
    of the other, 3.5 (the optimum is 3).

    >>> from skyquery.routing.problem import Cells, Drone
    >>> cells = Cells.from_columns(x_m=[10.0, -10.0], y_m=[0.0, 0.0], prize=[3.0, 1.0])
    >>> def p(b):
    ...     return RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, b, 1.0),), cells)
    >>> round(knapsack_bound(p(40.0)), 6), round(knapsack_bound(p(25.0)), 6)
    (4.0, 3.5)
    """
    cand, reason = candidate_cells(problem)
    if reason is not None or not problem.drones:
        return 0.0
    k = len(problem.drones)
    D = problem.distance_m
    cn = problem.cell_node(cand)
    others = np.concatenate([np.arange(1 + k), cn])
    # Distances from each candidate to every other node (itself excluded).
    sub = D[np.ix_(cn, others)].copy()
    sub[np.arange(len(cn)), 1 + k + np.arange(len(cn))] = np.inf
    two = np.sort(sub, axis=1)[:, :2]
    speed = np.array([d.speed_mps for d in problem.drones])
    battery = np.array([d.battery_s for d in problem.drones])
    w_s = problem.cells.dwell_s[cand] + two.sum(axis=1) / (2 * speed.max())
    first_m = D[np.ix_(np.arange(1, 1 + k), cn)].min(axis=1)
    last_m = float(D[cn, 0].min())
    spare_s = np.maximum(battery * (1 + BATTERY_RTOL) - (first_m + last_m) / (2 * speed), 0.0)
    budget = float(spare_s.sum())
    prize = problem.cells.prize[cand]
    order = np.argsort(-prize / w_s, kind="stable")
    cum = np.cumsum(w_s[order])
    full = int(np.searchsorted(cum, budget, side="right"))
    total = float(prize[order[:full]].sum())
    if full < len(order):
        left = budget - (float(cum[full - 1]) if full else 0.0)
        total += float(prize[order[full]]) * left / float(w_s[order[full]])
    return total
