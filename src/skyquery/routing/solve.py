"""One entry point, :func:`solve`, over the OR-Tools and PyVRP back ends.

The back ends work on integers, so :func:`solve` scales the problem first
(:class:`ScaledProblem`) and checks every route in floating point afterwards:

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

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from skyquery.arrays import IntArray
from skyquery.errors import ParamError, RoutingError
from skyquery.routing.problem import BATTERY_RTOL, Plan, Route, RoutingProblem

#: The longest search :func:`solve` accepts (a day): a longer budget is a typo, and "best"
#: would hold the caller that long even on a tiny instance (PyVRP searches to its limit).
MAX_TIME_LIMIT_S = 86400.0

#: Solver names accepted by :func:`solve`; ``"best"`` chains both and keeps the better plan.
SOLVERS: tuple[str, ...] = ("ortools", "pyvrp", "best")

#: Integer time units of the largest battery.
TIME_UNITS = 10_000_000
#: Integer arc-cost units that all batteries together can fly at most.
COST_BUDGET = 100_000
#: Objective weight of one quantised prize step; above any plan's total arc cost.
PRIZE_UNIT = COST_BUDGET + 1
#: Quantisation steps of the largest prize.
PRIZE_STEPS = 10_000
#: Share of the ``"best"`` solver's budget that PyVRP gets; OR-Tools has the rest.
BEST_PYVRP_SHARE = 0.8


@dataclass(frozen=True)
class RouteParams:
    """How :func:`solve` runs.

    Parameters
    ----------
    solver : {"ortools", "pyvrp", "best"}
        The back end; ``"best"`` runs PyVRP for 80 % of the time, then OR-Tools
        from PyVRP's routes, and keeps the higher score.
    time_limit_s : float
        Wall-clock budget of the search (> 0).
    seed : int
        Random seed of the search (PyVRP; OR-Tools is deterministic).
    max_iterations : int or None
        PyVRP only: stop after this many iterations of its search (or at ``time_limit_s``,
        whichever comes first). With a generous time limit the plan is then the same on a
        fast or a loaded machine; a wall-clock budget alone is not reproducible.
    """

    solver: str = "ortools"
    time_limit_s: float = 1.0
    seed: int = 0
    max_iterations: int | None = None

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ParamError(f"solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")
        if not (isinstance(self.time_limit_s, int | float) and math.isfinite(self.time_limit_s)):
            raise ParamError(f"time_limit_s must be a finite number, got {self.time_limit_s!r}")
        if not 0 < self.time_limit_s <= MAX_TIME_LIMIT_S:
            raise ParamError(
                f"time_limit_s must be in (0, {MAX_TIME_LIMIT_S:g}] seconds, "
                f"got {self.time_limit_s:g}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParamError(f"seed must be a non-negative integer, got {self.seed!r}")
        it = self.max_iterations
        if it is not None:
            if isinstance(it, bool) or not isinstance(it, int) or it < 1:
                raise ParamError(f"max_iterations must be an integer >= 1 or None, got {it!r}")
            if self.solver != "pyvrp":
                raise ParamError(
                    f"max_iterations applies to the pyvrp solver only, got solver {self.solver!r}"
                )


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


Backend = Callable[[ScaledProblem, float, int], list[list[int]]]


def _backend(name: str) -> Backend:
    # Imported lazily: each back end pulls in a large native library.
    if name == "ortools":
        from skyquery.routing.solve_ortools import solve_ortools

        return solve_ortools
    from skyquery.routing.solve_pyvrp import solve_pyvrp

    return solve_pyvrp


def _empty(problem: RoutingProblem, solver: str, t0: float, reason: str) -> Plan:
    routes = tuple(
        Route(i, np.zeros(0, np.int64), problem.route_duration_s(i, []), 0.0)
        for i in range(len(problem.drones))
    )
    return Plan(routes, 0.0, solver, time.perf_counter() - t0, reason=reason)


def candidate_cells(problem: RoutingProblem) -> tuple[IntArray, str | None]:
    """Cells worth routing: unclaimed, positive prize, reachable by some drone alone.

    Returns the cell indices and, when there are none, the reason.
    """
    cells = problem.cells
    if len(cells) == 0:
        return np.zeros(0, np.int64), "the problem has no cells"
    keep = ~np.isin(cells.ids, np.asarray(problem.claimed_ids, dtype=np.int64))
    if not keep.any():
        return np.zeros(0, np.int64), "every cell is already on a flying drone's route"
    keep &= cells.prize > 0
    if not keep.any():
        return np.zeros(0, np.int64), "no unclaimed cell has a positive prize"
    keep &= _reach(problem).any(axis=0)
    if not keep.any():
        return np.zeros(0, np.int64), (
            "no cell with a prize can be visited within any drone's battery"
        )
    return np.flatnonzero(keep).astype(np.int64), None


def _reach(problem: RoutingProblem) -> npt.NDArray[np.bool_]:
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
        allowed=_reach(problem)[:, cells],
    )


def repair(problem: RoutingProblem, drone: int, cells: list[int]) -> tuple[list[int], int]:
    """Drop cells until the route fits the battery in float64; returns (route, dropped).

    Each step drops the cell that loses the least prize per second saved. Removing a cell
    never lengthens a route (both metrics obey the triangle inequality).
    """
    limit = problem.drones[drone].battery_s * (1 + BATTERY_RTOL)
    route = list(cells)
    dropped = 0
    while route and problem.route_duration_s(drone, route) > limit:
        base = problem.route_duration_s(drone, route)
        best, best_ratio = 0, math.inf
        for i in range(len(route)):
            saved = base - problem.route_duration_s(drone, route[:i] + route[i + 1 :])
            ratio = float(problem.cells.prize[route[i]]) / max(saved, 1e-300)
            if ratio < best_ratio:
                best, best_ratio = i, ratio
        del route[best]
        dropped += 1
    return route, dropped


def _finish(
    problem: RoutingProblem, raw: list[list[int]], cand: IntArray, solver: str, t0: float
) -> Plan:
    routes = []
    seen: set[int] = set()
    repaired = 0
    for v, visits in enumerate(raw):
        cells = []
        for c in visits:
            ci = int(cand[c])
            if ci in seen:  # a back end never does this; the guard keeps plans valid
                continue
            seen.add(ci)
            cells.append(ci)
        cells, dropped = repair(problem, v, cells)
        repaired += dropped
        arr = np.asarray(cells, dtype=np.int64)
        routes.append(
            Route(
                v,
                arr,
                problem.route_duration_s(v, arr),
                float(problem.cells.prize[arr].sum()),
            )
        )
    score = float(sum(r.prize for r in routes))
    return Plan(tuple(routes), score, solver, time.perf_counter() - t0, repaired=repaired)


def solve(
    problem: RoutingProblem,
    solver: str = "ortools",
    time_limit_s: float = 1.0,
    *,
    seed: int = 0,
    max_iterations: int | None = None,
) -> Plan:
    """Route the problem's drones to collect the most prize within their batteries.

    Parameters
    ----------
    problem : RoutingProblem
        Depot, drones and cells.
    solver : {"ortools", "pyvrp", "best"}
        OR-Tools (best insertion, then guided local search), PyVRP (prize-collecting
        iterated local search), or both: PyVRP for 80 % of the time, then
        OR-Tools from PyVRP's routes, keeping the better plan.
    time_limit_s : float
        Search budget in seconds.
    seed : int
        Random seed (PyVRP).
    max_iterations : int or None
        PyVRP only: an iteration budget (the search also stops at ``time_limit_s``), which
        makes the plan reproducible across machines and loads.

    Returns
    -------
    Plan
        One route per drone; every route fits its battery in float64. An empty plan
        carries the reason (no drones, no cells, nothing reachable, ...).

    Raises
    ------
    ParamError
        For an unknown solver or a bad time limit.
    RoutingError
        When a drone cannot even fly straight to the depot within its battery.

    Examples
    --------
    >>> from skyquery.routing.problem import Cells, Drone
    >>> p = RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, 25.0, 1.0),),
    ...                    Cells.from_columns(x_m=[10.0, 0.0], y_m=[0.0, 30.0], prize=[1, 5]))
    >>> solve(p, time_limit_s=0.1).routes[0].cells.tolist()
    [0]
    """
    params = RouteParams(
        solver=solver, time_limit_s=time_limit_s, seed=seed, max_iterations=max_iterations
    )
    t0 = time.perf_counter()
    if not problem.drones:
        return _empty(problem, "none", t0, "there are no drones to route")
    for i, d in enumerate(problem.drones):
        home_s = problem.route_duration_s(i, [])
        if home_s > d.battery_s * (1 + BATTERY_RTOL):
            raise RoutingError(
                f"drone {d.name!r} needs {home_s:.6g} s to reach the depot but has "
                f"{d.battery_s:.6g} s of battery left"
            )
    cand, reason = candidate_cells(problem)
    if reason is not None:
        return _empty(problem, "none", t0, reason)
    scaled = scale(problem, cand)
    if params.max_iterations is not None:
        from skyquery.routing.solve_pyvrp import solve_pyvrp

        raw = solve_pyvrp(scaled, params.time_limit_s, params.seed, params.max_iterations)
        return _finish(problem, raw, cand, params.solver, t0)
    if params.solver != "best":
        raw = _backend(params.solver)(scaled, params.time_limit_s, params.seed)
        return _finish(problem, raw, cand, params.solver, t0)
    # PyVRP first, for most of the budget: alone it reaches every benchmark optimum, but
    # with half of 1.2 s it missed two Tsiligirides optima and with two thirds of 1.6 s
    # one (on a loaded machine). Then OR-Tools' guided local search from PyVRP's routes,
    # a second opinion that starts from a good solution.
    from skyquery.routing.solve_ortools import solve_ortools

    first_s = params.time_limit_s * BEST_PYVRP_SHARE
    first = _backend("pyvrp")(scaled, first_s, params.seed)
    left = max(params.time_limit_s - (time.perf_counter() - t0), params.time_limit_s / 20)
    raw = solve_ortools(scaled, left, params.seed, initial=first)
    plans = [_finish(problem, raw, cand, "ortools", t0), _finish(problem, first, cand, "pyvrp", t0)]
    best = max(plans, key=lambda p: p.score)  # ties keep OR-Tools, the paper's solver
    return Plan(
        best.routes, best.score, best.solver, time.perf_counter() - t0, repaired=best.repaired
    )
