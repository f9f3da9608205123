"""The OR-Tools back end, as in the paper: one disjunction per cell (penalty = prize),
a best-insertion first solution, then guided local search until the time limit.

The time dimension (flight plus dwell, per drone speed) is capped by each battery; the
arc cost is the scaled distance, which only breaks ties between equal prizes.

Guided local search escapes a local optimum by adding ``lambda * arc cost`` to each arc
it penalises. With OR-Tools' default ``lambda = 0.1`` and arc costs that are tiny next to
the prizes (they only break ties), those penalties never outweigh one prize step, so the
search stalls at its first local optimum. The coefficient is therefore scaled to the
problem: ``GLS_LAMBDA_REL`` times the mean prize weight over the mean arc cost, so a few
penalties on an arc are worth about one prize. Measured at 1 s on 22 instances that
the default missed (every third Tsiligirides and every fourth TOP miss): mean gap 9.7 %
with the default, 6.2 / 5.7 / 2.8 / 2.8 % with 0.1 / 0.3 / 1 / 3 times the ratio.

Optionally the search starts from given routes (``initial``, e.g. PyVRP's), read with
``ReadAssignmentFromRoutes``; the ``"best"`` solver uses that.
"""

from __future__ import annotations

import time

import numpy as np
from ortools.constraint_solver import pywrapcp, routing_enums_pb2
from ortools.util import optional_boolean_pb2

from skyquery.routing.solve import ScaledProblem

#: Best insertion costs about n^3 model evaluations: at 600 cells it does not finish in
#: 3 s, so larger problems start from the cheapest-arc path instead.
BEST_INSERTION_MAX_CELLS = 150

#: Operators off by default in OR-Tools that swap a visited cell for a dropped one;
#: without them a tight battery leaves the search few ways to trade prizes.
EXTRA_OPERATORS: tuple[str, ...] = (
    "use_extended_swap_active",
    "use_relocate_and_make_active",
    "use_exchange_and_make_active",
    "use_exchange_path_start_ends_and_make_active",
)


#: Guided local search coefficient relative to (mean prize weight / mean arc cost).
GLS_LAMBDA_REL = 1.0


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

    ``seed`` is unused: OR-Tools' search is deterministic for a given time budget.
    ``initial`` gives per drone the candidate cells of a starting solution.
    """
    del seed
    t0 = time.perf_counter()
    k, n = sp.n_drones, sp.n_cells
    n_nodes = 1 + k + n
    manager = pywrapcp.RoutingIndexManager(n_nodes, k, list(range(1, k + 1)), [0] * k)
    routing = pywrapcp.RoutingModel(manager)

    cost_cb = routing.RegisterTransitMatrix(sp.cost.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(cost_cb)

    # Drones with the same speed share one time matrix.
    registered: list[tuple[np.ndarray, int]] = []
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
    fss = routing_enums_pb2.FirstSolutionStrategy
    params.first_solution_strategy = (
        fss.BEST_INSERTION if n <= BEST_INSERTION_MAX_CELLS else fss.PATH_CHEAPEST_ARC
    )
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    params.guided_local_search_lambda_coefficient = gls_lambda(sp)
    for op in EXTRA_OPERATORS:
        setattr(params.local_search_operators, op, optional_boolean_pb2.BOOL_TRUE)
    # The budget covers the model build too, so that solve() keeps its time limit.
    left_s = time_limit_s - (time.perf_counter() - t0)
    params.time_limit.FromMicroseconds(max(int(left_s * 1e6), 1000))
    start = None
    if initial is not None and any(initial):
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
