"""The OR-Tools back end, as in the paper: one disjunction per cell (penalty = prize),
a best-insertion first solution, then guided local search until the time limit.

The time dimension (flight plus dwell, per drone speed) is capped by each battery; the
arc cost is the scaled distance, which only breaks ties between equal prizes.
"""

from __future__ import annotations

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


def solve_ortools(sp: ScaledProblem, time_limit_s: float, seed: int = 0) -> list[list[int]]:
    """Solve a scaled problem; returns, per drone, the visited candidate cells in order.

    ``seed`` is unused: OR-Tools' search is deterministic for a given time budget.
    """
    del seed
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
    for op in EXTRA_OPERATORS:
        setattr(params.local_search_operators, op, optional_boolean_pb2.BOOL_TRUE)
    params.time_limit.FromMicroseconds(max(int(time_limit_s * 1e6), 1000))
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
