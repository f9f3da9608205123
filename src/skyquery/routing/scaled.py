"""The integer problem that a back end solves (:class:`ScaledProblem`), and :func:`scale`.

The back ends work on integers, so :func:`skyquery.routing.solve.solve` scales the problem
first and checks every route in floating point afterwards:

- *Time* (flight plus dwell) is scaled so the largest battery is about 1e7 units, and
  every leg, every dwell and every battery is rounded **down**. A sum of rounded-down
  terms is never larger than the rounded-down sum, so a route that fits the battery
  exactly also fits it in integers: the rounding never hides an optimal route. The
  opposite error (a route that fits in integers but overruns by a few 1e-7 of the
  battery) is caught by the float check and repaired by dropping cells.
- *Prizes* dominate the objective lexicographically: each is quantised to at most 1e4
  steps (integer prizes up to 1e4 are kept exact) and multiplied by ``PRIZE_UNIT``,
  which is larger than the total arc cost of any plan (arc costs are distances scaled
  so that all batteries together fly at most ``COST_BUDGET`` units). The flight
  distance therefore only breaks ties between equal prizes. A positive prize never
  rounds to zero, the classic way to get an empty solution from bad scaling.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from skyquery.arrays import IntArray
from skyquery.routing.problem import BATTERY_RTOL, RoutingProblem

#: Integer time units of the largest battery.
TIME_UNITS = 10_000_000
#: Integer arc-cost units that all batteries together can fly at most.
COST_BUDGET = 100_000
#: Objective weight of one quantised prize step; above any plan's total arc cost.
PRIZE_UNIT = COST_BUDGET + 1
#: Quantisation steps of the largest prize.
PRIZE_STEPS = 10_000


@dataclass(frozen=True)
class ScaledProblem:
    """The integer problem a back end solves.

    Nodes: 0 is the depot, ``1..k`` the drone starts, ``k+1..k+n`` the candidate cells.

    Parameters
    ----------
    n_drones, n_cells : int
        Sizes.
    time : array of shape (k, N, N)
        Per drone: leg time from node i to node j plus the dwell at node i, rounded down.
    cost : array of shape (N, N)
        Arc cost (scaled distance), the tie-breaker.
    dwell : array of shape (N,)
        Dwell time per node, rounded down (zero at the depot and the starts).
    travel : array of shape (k, N, N)
        Per drone: leg time alone, rounded down.
    battery : array of shape (k,)
        Battery per drone in time units, rounded down.
    prize : array of shape (n,)
        Objective weight of each candidate cell.
    allowed : array of bool, shape (k, n)
        Whether drone v could visit cell c alone within its battery.
    """

    n_drones: int
    n_cells: int
    time: IntArray
    cost: IntArray
    dwell: IntArray
    travel: IntArray
    battery: IntArray
    prize: IntArray
    allowed: npt.NDArray[np.bool_]


def reachable(problem: RoutingProblem) -> npt.NDArray[np.bool_]:
    """(k, n): drone v can fly start → cell → depot within its battery."""
    k = len(problem.drones)
    D = problem.distance_m
    cn = problem.cell_node(np.arange(len(problem.cells)))
    speed = np.array([d.speed_mps for d in problem.drones])
    battery = np.array([d.battery_s for d in problem.drones])
    via_m = D[1 : 1 + k][:, cn] + D[cn, 0][None, :]
    need_s = via_m / speed[:, None] + problem.cells.dwell_s[None, :]
    return np.asarray(need_s <= battery[:, None] * (1 + BATTERY_RTOL))


def scale(problem: RoutingProblem, cells: IntArray) -> ScaledProblem:
    """Integer version of ``problem`` restricted to ``cells`` (see the module docstring)."""
    k = len(problem.drones)
    nodes = np.concatenate([np.arange(1 + k), problem.cell_node(cells)]).astype(np.int64)
    D = problem.distance_m[np.ix_(nodes, nodes)]
    speed = np.array([d.speed_mps for d in problem.drones], dtype=np.float64)
    battery = np.array([d.battery_s for d in problem.drones], dtype=np.float64)
    s = TIME_UNITS / max(float(battery.max()), 1e-12)
    dwell_s = np.concatenate([np.zeros(1 + k), problem.cells.dwell_s[cells]])
    travel = np.floor(D[None, :, :] / speed[:, None, None] * s).astype(np.int64)
    dwell = np.floor(dwell_s * s).astype(np.int64)
    time_ = travel + dwell[None, :, None]
    for v in range(k):
        np.fill_diagonal(time_[v], 0)
    cost_scale = COST_BUDGET / max(float((battery * speed).sum()), 1e-12)
    cost = np.floor(D * cost_scale).astype(np.int64)
    prizes = problem.cells.prize[cells]
    pmax = float(prizes.max())
    integral = bool(np.all(prizes == np.rint(prizes))) and pmax <= PRIZE_STEPS
    steps = prizes if integral else prizes * (PRIZE_STEPS / pmax)
    prize = np.maximum(np.rint(steps), 1).astype(np.int64) * PRIZE_UNIT
    return ScaledProblem(
        n_drones=k,
        n_cells=len(cells),
        time=time_,
        cost=cost,
        dwell=dwell,
        travel=travel,
        battery=np.floor(battery * s * (1 + BATTERY_RTOL)).astype(np.int64),
        prize=prize,
        allowed=reachable(problem)[:, cells],
    )
