"""The PyVRP back end: optional clients carrying prizes, iterated local search.

Time (flight plus dwell) is the shift-duration constraint of each vehicle type; the
scaled distance is the arc cost that breaks ties between equal prizes. Drones with the
same start, speed and battery share one vehicle type, which removes symmetric copies
from the search (a TOP instance's team is one type with ``num_available = m``).
"""

from __future__ import annotations

import warnings
from typing import Any, cast

import numpy as np
from pyvrp import (
    Client,
    Depot,
    IteratedLocalSearchParams,
    Location,
    ProblemData,
    Solution,
    SolveParams,
    VehicleType,
)
from pyvrp import Route as PyvrpRoute
from pyvrp import solve as pyvrp_solve
from pyvrp.exceptions import PenaltyBoundWarning
from pyvrp.stop import MaxIterations, MaxRuntime, MultipleCriteria, StoppingCriterion

from skyquery.routing.scaled import ScaledProblem


def solve_pyvrp(
    sp: ScaledProblem,
    time_limit_s: float,
    seed: int = 0,
    max_iterations: int | None = None,
    initial: list[list[int]] | None = None,
    history_length: int | None = None,
) -> list[list[int]]:
    """Solve a scaled problem; returns, per drone, the visited candidate cells in order.

    The search stops at ``time_limit_s`` or, when given, after ``max_iterations``
    iterations, whichever comes first. With ``initial`` (per drone, the candidate cells
    of a starting solution that fits every battery) the iterated local search starts from
    it instead of from a random solution improved by local search. ``history_length``
    sets the late-acceptance history of the search (None: PyVRP's default).
    """
    k, n = sp.n_drones, sp.n_cells
    n_nodes = 1 + k + n
    locations = [Location(0.0, 0.0) for _ in range(n_nodes)]
    depots = [Depot(location=i) for i in range(1 + k)]  # depot index == node index
    clients = [
        Client(
            location=1 + k + c,
            service_duration=int(sp.dwell[1 + k + c]),
            prize=int(sp.prize[c]),
            required=False,
        )
        for c in range(n)
    ]

    # One routing profile per distinct travel-time matrix (per distinct speed).
    profiles: list[np.ndarray] = []
    profile_of = []
    for v in range(k):
        for p, mat in enumerate(profiles):
            if np.array_equal(mat, sp.travel[v]):
                profile_of.append(p)
                break
        else:
            profile_of.append(len(profiles))
            profiles.append(sp.travel[v])

    # Group drones that are interchangeable: same start point, profile and battery.
    groups: dict[tuple[bytes, int, int], list[int]] = {}
    for v in range(k):
        key = (sp.cost[1 + v].tobytes(), profile_of[v], int(sp.battery[v]))
        groups.setdefault(key, []).append(v)
    vehicle_types = [
        VehicleType(
            num_available=len(members),
            start_depot=1 + members[0],
            end_depot=0,
            shift_duration=int(sp.battery[members[0]]),
            profile=profile_of[members[0]],
        )
        for members in groups.values()
    ]
    data = ProblemData(
        locations=locations,
        clients=clients,
        depots=depots,
        vehicle_types=vehicle_types,
        # PyVRP's stubs spell the matrix type as ndarray[int], which no real array has.
        distance_matrices=cast(Any, [sp.cost for _ in profiles]),
        duration_matrices=cast(Any, profiles),
    )
    with warnings.catch_warnings():
        # Raised when the penalty for a violated battery saturates; the float check
        # and repair in solve() keep the plan feasible either way.
        warnings.simplefilter("ignore", PenaltyBoundWarning)
        stop: StoppingCriterion = MaxRuntime(time_limit_s)
        if max_iterations is not None:
            stop = MultipleCriteria([MaxIterations(max_iterations), stop])
        members_of = list(groups.values())
        start = _initial_solution(data, members_of, k, initial) if initial else None
        result = pyvrp_solve(
            data,
            stop=stop,
            seed=seed,
            collect_stats=False,
            display=False,
            initial_solution=start,
            params=_params(history_length),
        )
    routes: list[list[int]] = [[] for _ in range(k)]
    if not result.best.is_feasible():
        return routes
    used = {i: 0 for i in range(len(vehicle_types))}
    for route in result.best.routes():
        t = route.vehicle_type()
        v = members_of[t][used[t]]
        used[t] += 1
        routes[v] = [int(a.idx) for a in route if a.is_client()]
    return routes


def _initial_solution(
    data: ProblemData, members_of: list[list[int]], k: int, initial: list[list[int]]
) -> Solution | None:
    """``initial`` (per drone, candidate cells) as a PyVRP solution; None when it is empty.

    A drone's route goes to the vehicle type of its group (PyVRP assigns the type's
    vehicles itself); a visit is the client's index, which is the cell's candidate
    position, as in the routes that :func:`solve_pyvrp` reads back.
    """
    del k
    type_of = {v: t for t, members in enumerate(members_of) for v in members}
    routes = [PyvrpRoute(data, list(r), type_of[v]) for v, r in enumerate(initial) if r]
    return Solution(data, routes) if routes else None


def _params(history_length: int | None) -> SolveParams:
    """PyVRP's default solve parameters, with the given late-acceptance history."""
    if history_length is None:
        return SolveParams()
    return SolveParams(ils=IteratedLocalSearchParams(history_length=history_length))
