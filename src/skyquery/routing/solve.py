"""One entry point, :func:`solve`, over the back ends of ``routing.backends.BACKENDS``.

:func:`solve` checks the drones, keeps the cells worth routing, scales the problem to
integers (:mod:`skyquery.routing.scaled`), runs the named back end, and checks every route
in floating point afterwards (:func:`repair` drops cells from a route that overruns).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from skyquery.arrays import IntArray
from skyquery.errors import RoutingError
from skyquery.routing.backends import BACKENDS, DEFAULT_SOLVER, RouteParams, Routes
from skyquery.routing.problem import BATTERY_RTOL, Plan, Route, RoutingProblem
from skyquery.routing.scaled import reachable, scale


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
    keep &= reachable(problem).any(axis=0)
    if not keep.any():
        return np.zeros(0, np.int64), (
            "no cell with a prize can be visited within any drone's battery"
        )
    return np.flatnonzero(keep).astype(np.int64), None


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


def _check_initial(problem: RoutingProblem, initial: Sequence[Sequence[int]]) -> None:
    """One route of cell ids per drone, or the one-line error."""
    k = len(problem.drones)
    if isinstance(initial, str | bytes) or len(initial) != k:
        got = f"{len(initial)} routes" if not isinstance(initial, str | bytes) else repr(initial)
        raise RoutingError(
            f"expected a warm start with one route (a list of cell ids) per drone, {k} in all, "
            f"got {got}"
        )
    for v, ids in enumerate(initial):
        if isinstance(ids, str | bytes) or not all(
            isinstance(c, int | np.integer) and not isinstance(c, bool) for c in ids
        ):
            raise RoutingError(
                f"expected the warm start of drone {problem.drones[v].name!r} to be a list of "
                f"cell ids (integers), got {ids!r}"
            )


def warm_routes(
    problem: RoutingProblem, cand: IntArray, initial: Sequence[Sequence[int]]
) -> list[list[int]]:
    """A warm start as back-end routes: per drone, positions in ``cand``, in order.

    ``initial`` holds, per drone of ``problem``, cell *ids* in visiting order (a previous
    plan, :func:`plan_cell_ids`). Between two rounds the cells move on: an id that is no
    longer a candidate (unknown, claimed, without prize, out of the drone's reach) or
    that an earlier drone already visits is dropped, and :func:`repair` then drops cells
    until each route fits its battery in float64 (so it also fits in integer time).

    Raises
    ------
    RoutingError
        When ``initial`` does not have one route per drone.

    Examples
    --------
    >>> from skyquery.routing.problem import Cells, Drone
    >>> p = RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, 25.0, 1.0),),
    ...                    Cells.from_columns(x_m=[10.0, 0.0], y_m=[0.0, 30.0], prize=[1, 5],
    ...                                       ids=[7, 8]))
    >>> warm_routes(p, np.array([0, 1]), [[9, 7, 8]])  # 9 is gone, 8 does not fit
    [[0]]
    """
    _check_initial(problem, initial)
    position = {int(problem.cells.ids[c]): i for i, c in enumerate(cand.tolist())}
    reach = reachable(problem)
    seen: set[int] = set()
    routes = []
    for v, ids in enumerate(initial):
        cells = []
        for cid in ids:
            i = position.get(int(cid))
            if i is None or i in seen or not reach[v, cand[i]]:
                continue
            seen.add(i)
            cells.append(int(cand[i]))
        fitted, _ = repair(problem, v, cells)
        routes.append([position[int(problem.cells.ids[c])] for c in fitted])
    return routes


def plan_cell_ids(problem: RoutingProblem, plan: Plan) -> list[list[int]]:
    """Per drone, the cell ids of ``plan``'s route in order: the next round's warm start.

    Examples
    --------
    >>> from skyquery.routing.problem import Cells, Drone
    >>> p = RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, 100.0, 1.0),),
    ...                    Cells.from_columns(x_m=[10.0], y_m=[0.0], prize=[1], ids=[42]))
    >>> plan_cell_ids(p, solve(p, time_limit_s=0.1))
    [[42]]
    """
    return [problem.cells.ids[r.cells].astype(int).tolist() for r in plan.routes]


def _finish(problem: RoutingProblem, raw: Routes, cand: IntArray, solver: str, t0: float) -> Plan:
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
    solver: str = DEFAULT_SOLVER,
    time_limit_s: float = 1.0,
    *,
    seed: int = 0,
    max_iterations: int | None = None,
    initial: Sequence[Sequence[int]] | None = None,
    history_length: int | None = None,
) -> Plan:
    """Route the problem's drones to collect the most prize within their batteries.

    Parameters
    ----------
    problem : RoutingProblem
        Depot, drones and cells.
    solver : str
        A back end of :data:`~skyquery.routing.backends.BACKENDS` (the default,
        :data:`~skyquery.routing.backends.DEFAULT_SOLVER`, is PyVRP): ``"ortools"``
        (multi-start, then guided local search), ``"pyvrp"`` (prize-collecting iterated
        local search), or ``"best"``: PyVRP for 80 % of the time, then OR-Tools from
        PyVRP's routes, keeping the better plan.
    time_limit_s : float
        Search budget in seconds.
    seed : int
        Random seed (PyVRP).
    max_iterations : int or None
        PyVRP only: an iteration budget (the search also stops at ``time_limit_s``), which
        makes the plan reproducible across machines and loads.
    initial : sequence of sequences of int, or None
        A warm start: per drone, cell *ids* in visiting order, typically the previous
        round's plan (:func:`plan_cell_ids`) while the priorities have moved. Cells that
        are no longer candidates are dropped and each route is cut to fit its battery
        (:func:`warm_routes`); every back end then searches from it (PyVRP's iterated
        local search, OR-Tools' guided local search; ``"best"`` hands it to PyVRP).
    history_length : int or None
        PyVRP and ``"best"``: the late-acceptance history of PyVRP's search (None: PyVRP's
        default, 300; :data:`~skyquery.routing.backends.SHORT_HISTORY` is tuned for short
        budgets on the scheduler's sizes).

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
        When a drone cannot even fly straight to the depot within its battery, or
        ``initial`` does not have one route per drone.

    Examples
    --------
    >>> from skyquery.routing.problem import Cells, Drone
    >>> p = RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, 25.0, 1.0),),
    ...                    Cells.from_columns(x_m=[10.0, 0.0], y_m=[0.0, 30.0], prize=[1, 5]))
    >>> solve(p, time_limit_s=0.1).routes[0].cells.tolist()
    [0]
    """
    params = RouteParams(
        solver=solver,
        time_limit_s=time_limit_s,
        seed=seed,
        max_iterations=max_iterations,
        history_length=history_length,
    )
    t0 = time.perf_counter()
    if initial is not None:
        _check_initial(problem, initial)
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
    start = warm_routes(problem, cand, initial) if initial is not None else None
    found = BACKENDS[params.solver].run(scaled, params, t0, start if start and any(start) else None)
    plans = [_finish(problem, raw, cand, name, t0) for name, raw in found.items()]
    best = max(plans, key=lambda p: p.score)  # ties keep the first
    return Plan(
        best.routes, best.score, best.solver, time.perf_counter() - t0, repaired=best.repaired
    )
