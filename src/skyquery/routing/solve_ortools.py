"""The OR-Tools back end, as in the paper: one disjunction per cell (penalty = prize),
a first solution, then guided local search until the time limit.

The time dimension (flight plus dwell, per drone speed) is capped by each battery; the
arc cost is the scaled distance, which only breaks ties between equal prizes (see
:mod:`skyquery.routing.scaled` for the scaling). On top of the plain set-up:

- *Ruin-and-recreate operators* (``EXTRA_OPERATORS``): OR-Tools' cheapest-insertion LNS
  over close nodes and over expensive chains, and the make-active swaps, which let a full
  battery trade prizes.
- *A scaled GLS coefficient* (:func:`gls_lambda`): ``GLS_LAMBDA_REL`` times the mean prize
  weight over the mean arc cost, so that guided local search's penalties can outweigh a
  prize step (OR-Tools' default ``lambda = 0.1`` never does, and the search stalls).
- *A multi-start*: small problems split the budget over the first-solution strategies of
  ``STARTS`` and keep the best plan; large ones (re-routing a city, where best insertion
  alone overruns the budget) use one start.
- *A final insertion pass* (:func:`insert_remaining`): any unvisited cell that still fits
  a route goes in at its cheapest position, in case the time limit stopped the search.

Optionally the search starts from given routes (``initial``, e.g. PyVRP's), read with
``ReadAssignmentFromRoutes``; the ``"best"`` solver uses that.

Each search runs in a worker process that is killed at a hard deadline (``deadline_s``,
:mod:`skyquery.routing.watchdog`), because OR-Tools can loop forever inside a
local-search operator. A stopped start gives no routes; the other starts and the
insertion pass still make the plan.

What each of these measured, and what did not help: ``docs/routing.md``.
"""

from __future__ import annotations

import time
from functools import partial

import numpy as np
from ortools.constraint_solver import pywrapcp, routing_enums_pb2
from ortools.util import optional_boolean_pb2

from skyquery.arrays import IntArray
from skyquery.routing.scaled import ScaledProblem
from skyquery.routing.watchdog import run_with_deadline

#: Best insertion costs about n^3 model evaluations: at 600 cells it does not finish in
#: 3 s, so larger problems use neither it nor a multi-start.
MULTI_START_MAX_CELLS = 150

#: First-solution strategies of the multi-start, each followed by guided local search
#: for an equal share of the budget; the best plan is kept.
STARTS: tuple[str, ...] = ("PATH_CHEAPEST_ARC", "ALL_UNPERFORMED", "SAVINGS")

#: The single start of problems with more than ``MULTI_START_MAX_CELLS`` cells.
LARGE_START = "PATH_CHEAPEST_ARC"

#: Least budget per start: a tiny budget runs fewer starts (at least one), so that each
#: still has time for its local search.
MIN_START_S = 0.1

#: Operators off by default in OR-Tools that swap a visited cell for a dropped one, or
#: remove a few visits and re-insert the best cells; without them a tight battery leaves
#: the search few ways to trade prizes.
EXTRA_OPERATORS: tuple[str, ...] = (
    "use_extended_swap_active",
    "use_relocate_and_make_active",
    "use_exchange_and_make_active",
    "use_exchange_path_start_ends_and_make_active",
    "use_global_cheapest_insertion_close_nodes_lns",
    "use_local_cheapest_insertion_close_nodes_lns",
    "use_global_cheapest_insertion_expensive_chain_lns",
    "use_local_cheapest_insertion_expensive_chain_lns",
)

#: Guided local search coefficient relative to (mean prize weight / mean arc cost).
GLS_LAMBDA_REL = 10.0


def gls_lambda(sp: ScaledProblem) -> float:
    """The guided-local-search coefficient for ``sp`` (see the module docstring)."""
    positive = sp.cost[sp.cost > 0]
    arc = float(positive.mean()) if positive.size else 1.0
    return GLS_LAMBDA_REL * float(sp.prize.mean()) / arc


def solve_ortools(
    sp: ScaledProblem,
    time_limit_s: float,
    seed: int = 0,
    initial: list[list[int]] | None = None,
) -> list[list[int]]:
    """Solve a scaled problem; returns, per drone, the visited candidate cells in order.

    Without ``initial``, a problem of at most ``MULTI_START_MAX_CELLS`` cells is solved
    once per first-solution strategy in ``STARTS`` (an equal share of the budget each,
    and no more starts than ``MIN_START_S`` allows) and the best plan is kept; a larger
    one is solved once from ``LARGE_START``. With
    ``initial`` (per drone, the candidate cells of a starting solution), one guided
    local search runs from it, and the start itself is kept if the search ends below it
    (or is stopped). Either way :func:`insert_remaining` finishes the plan.

    ``seed`` is unused: OR-Tools' search is deterministic for a given time budget.
    """
    del seed
    t0 = time.perf_counter()

    def left_s() -> float:
        # The budget covers the model builds too, so that solve() keeps its time limit.
        return time_limit_s - (time.perf_counter() - t0)

    if initial is not None and any(initial):
        best = _guarded_search(sp, LARGE_START, left_s(), initial)
        if _value(sp, initial) > _value(sp, best):
            best = [list(r) for r in initial]
    else:
        starts = STARTS if sp.n_cells <= MULTI_START_MAX_CELLS else (LARGE_START,)
        starts = starts[: max(1, min(len(starts), int(time_limit_s / MIN_START_S)))]
        best = [[] for _ in range(sp.n_drones)]
        for i, strategy in enumerate(starts):
            routes = _guarded_search(sp, strategy, left_s() / (len(starts) - i), None)
            if _value(sp, routes) > _value(sp, best):
                best = routes
    return insert_remaining(sp, best)


def _guarded_search(
    sp: ScaledProblem, strategy: str, limit_s: float, initial: list[list[int]] | None
) -> list[list[int]]:
    """:func:`_search` in a worker process that is killed ``deadline_s(limit_s)`` later.

    OR-Tools can loop forever inside a local-search operator (see
    :mod:`skyquery.routing.watchdog`); a search that overruns gives no routes, and the
    other starts and :func:`insert_remaining` still make the plan.
    """
    job = partial(_search, sp, strategy, limit_s, initial)
    routes = run_with_deadline(job, deadline_s(limit_s))
    return routes if routes is not None else [[] for _ in range(sp.n_drones)]


def deadline_s(limit_s: float) -> float:
    """How long a search with a ``limit_s`` budget may take before it is stopped: the
    budget, plus half of it and 0.5 s for the model build and the pickles."""
    return max(limit_s, 0.0) * 1.5 + 0.5


def _value(sp: ScaledProblem, routes: list[list[int]]) -> tuple[int, int]:
    """(prize weight, -arc cost) of a plan: larger is better."""
    k = sp.n_drones
    prize = sum(int(sp.prize[c]) for r in routes for c in r)
    cost = 0
    for v, r in enumerate(routes):
        path = np.array([1 + v, *(1 + k + c for c in r), 0], dtype=np.int64)
        cost += int(sp.cost[path[:-1], path[1:]].sum())
    return prize, -cost


def _search(
    sp: ScaledProblem, strategy: str, limit_s: float, initial: list[list[int]] | None
) -> list[list[int]]:
    """One model, one first solution (or ``initial``), then guided local search."""
    k, n = sp.n_drones, sp.n_cells
    n_nodes = 1 + k + n
    manager = pywrapcp.RoutingIndexManager(n_nodes, k, list(range(1, k + 1)), [0] * k)
    routing = pywrapcp.RoutingModel(manager)

    cost_cb = routing.RegisterTransitMatrix(sp.cost.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(cost_cb)

    # Drones with the same speed share one time matrix.
    registered: list[tuple[IntArray, int]] = []
    time_cbs = []
    for v in range(k):
        for mat, cb in registered:
            if np.array_equal(mat, sp.time[v]):
                time_cbs.append(cb)
                break
        else:
            cb = routing.RegisterTransitMatrix(sp.time[v].tolist())
            registered.append((sp.time[v], cb))
            time_cbs.append(cb)
    routing.AddDimensionWithVehicleTransitAndCapacity(
        time_cbs, 0, [int(b) for b in sp.battery], True, "time"
    )

    all_allowed = bool(sp.allowed.all())
    for c in range(n):
        index = manager.NodeToIndex(1 + k + c)
        routing.AddDisjunction([index], int(sp.prize[c]))
        if not all_allowed:
            # SetAllowedVehiclesForIndex's Span argument does not convert from Python in
            # this OR-Tools build; restricting the vehicle variable is equivalent
            # (-1 keeps "unperformed" allowed).
            routing.VehicleVar(index).SetValues(
                [-1, *(int(v) for v in np.flatnonzero(sp.allowed[:, c]))]
            )

    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = getattr(routing_enums_pb2.FirstSolutionStrategy, strategy)
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    params.guided_local_search_lambda_coefficient = gls_lambda(sp)
    for op in EXTRA_OPERATORS:
        setattr(params.local_search_operators, op, optional_boolean_pb2.BOOL_TRUE)
    params.time_limit.FromMicroseconds(max(int(limit_s * 1e6), 1000))
    start = None
    if initial is not None:
        routing.CloseModelWithParameters(params)
        start = routing.ReadAssignmentFromRoutes(
            [[manager.NodeToIndex(1 + k + c) for c in r] for r in initial], True
        )
    if start is not None:
        solution = routing.SolveFromAssignmentWithParameters(start, params)
    else:
        solution = routing.SolveWithParameters(params)
    if solution is None:
        return [[] for _ in range(k)]
    routes = []
    for v in range(k):
        visits = []
        index = solution.Value(routing.NextVar(routing.Start(v)))
        while not routing.IsEnd(index):
            visits.append(manager.IndexToNode(index) - 1 - k)
            index = solution.Value(routing.NextVar(index))
        routes.append(visits)
    return routes


def insert_remaining(sp: ScaledProblem, routes: list[list[int]]) -> list[list[int]]:
    """Insert unvisited cells that still fit a battery, each at its cheapest position.

    Greedy: among the unvisited cells that fit some route (in the integer time of ``sp``),
    the one with the largest prize goes in first, at the position and drone that add the
    least time (ties: the lower drone); repeat until none fits. Routes are not reordered.

    Parameters
    ----------
    sp : ScaledProblem
        The integer problem.
    routes : list of list of int
        Per drone, the visited candidate cells in order.

    Returns
    -------
    list of list of int
        The routes with the inserted cells (new lists; ``routes`` is not changed).

    Examples
    --------
    A drone with room for one more cell on its way gets it (see the tests for numbers).
    """
    k = sp.n_drones
    out = [list(r) for r in routes]
    free = np.ones(sp.n_cells, dtype=bool)
    for r in out:
        free[r] = False
    while free.any():
        best: tuple[int, int, int] | None = None  # (prize, -added time, -drone): max
        where = (0, 0, 0)
        cells = np.flatnonzero(free)
        for v in range(k):
            ok = cells[sp.allowed[v, cells]]
            if ok.size == 0:
                continue
            path = np.array([1 + v, *(1 + k + c for c in out[v]), 0], dtype=np.int64)
            T = sp.time[v]
            duration = int(T[path[:-1], path[1:]].sum())
            a, b, x = path[:-1], path[1:], 1 + k + ok
            # delta[i, j]: extra time of inserting cell ok[i] between path[j] and path[j+1].
            delta = T[np.ix_(x, b)] + T[np.ix_(a, x)].T - T[a, b][None, :]
            pos = delta.argmin(axis=1)
            dmin = delta[np.arange(len(ok)), pos]
            fits = np.flatnonzero(duration + dmin <= sp.battery[v])
            if fits.size == 0:
                continue
            # The largest prize first, then the least added time.
            i = fits[np.lexsort((dmin[fits], -sp.prize[ok[fits]]))[0]]
            key = (int(sp.prize[ok[i]]), -int(dmin[i]), -v)
            if best is None or key > best:
                best, where = key, (v, int(pos[i]), int(ok[i]))
        if best is None:
            break
        v, pos, c = where
        out[v].insert(pos, c)
        free[c] = False
    return out
