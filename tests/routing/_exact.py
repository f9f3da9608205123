"""An exact solver for small routing problems: a flow MIP that proves optimality, for the
routing tests and ``bench/route_exact.py``.

It settles what the heuristics cannot: whether a benchmark's best-known score is
reachable at all with exact Euclidean distances. It is for small problems (a few
drones, tens of reachable cells), not for the live loop. It is test and benchmark code,
not part of the package: the bench imports it from here (it puts ``tests/routing`` on
its path).

The model is the single-commodity flow formulation of the team orienteering problem,
solved by HiGHS' branch and cut (through :func:`scipy.optimize.milp`). Drones that are
interchangeable (same start, speed and battery) form one *group*, and a group shares
one graph, which removes their symmetric copies. For group ``g``, node 0 is the depot
node: it stands for the group's start on outgoing arcs and for the landing pad on
incoming arcs, so every path from it back to it is one route.

- ``x[g, a, b]`` (binary) says that a drone of the group flies arc ``a -> b``. At most
  ``m_g`` arcs leave the depot; each cell has in-degree = out-degree = ``y[g, c]``, and
  ``sum_g y[g, c] <= 1``. The objective is ``sum prize[c] * y[g, c]``.
- ``f[g, a, b]`` (continuous) is the battery left before flying ``a -> b``. It is at most
  the battery less the direct time from the start to ``a``, at least the arc time plus
  the direct time from ``b`` home, and it drops by the arc time at every cell. By the
  triangle inequality these bounds hold on every real route, and the flow forbids
  cycles that miss the depot (each cycle would have to lose no time).
- For a group of one drone, two cells that no order fits into its route (start, both,
  depot) are never both visited: ``y[g, c] + y[g, e] <= 1``. A short battery makes many
  such pairs, and they tighten the bound.

Arc times are scaled down by ``1 - 1e-9`` and the battery up by ``1 + 1e-9`` before
solving, so the MIP's feasibility tolerance can only make the model *larger*: its
optimum is an upper bound on the true one. Every route of its answer is re-checked in
float64 (:meth:`RoutingProblem.route_duration_s`). A route that overruns, or a cycle
of cells that misses the depot (possible only between cells at the same point), is
forbidden with a cut and the MIP is solved again. The first answer whose routes all
fit is optimal.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import coo_matrix

from skyquery.arrays import FloatArray, IntArray
from skyquery.errors import ParamError
from skyquery.routing.problem import BATTERY_RTOL, Plan, Route, RoutingProblem
from skyquery.routing.scaled import reachable
from skyquery.routing.solve import candidate_cells

#: Relative slack that makes the MIP a relaxation despite its feasibility tolerance.
RELAX = 1e-9
#: At most this many re-solves after cuts before giving up on a proof.
MAX_ROUNDS = 50


@dataclass(frozen=True)
class ExactParams:
    """How :func:`solve_exact` runs.

    Parameters
    ----------
    time_limit_s : float
        Wall-clock budget of all MIP solves together (> 0).
    """

    time_limit_s: float = 120.0

    def __post_init__(self) -> None:
        ok = isinstance(self.time_limit_s, int | float) and not isinstance(self.time_limit_s, bool)
        if not ok or not np.isfinite(self.time_limit_s) or self.time_limit_s <= 0:
            raise ParamError(f"time_limit_s must be a finite number > 0, got {self.time_limit_s!r}")


@dataclass(frozen=True)
class ExactResult:
    """The answer of :func:`solve_exact`.

    Parameters
    ----------
    plan : Plan
        The best plan found (``solver="exact"``); every route fits its battery in float64.
    optimal : bool
        True when ``plan.score`` is proven optimal.
    bound : float
        An upper bound on the optimal score (the score itself when optimal).
    cuts : int
        Routes or cycles that the MIP proposed, that failed the float64 check, and
        that were forbidden before the final answer.
    """

    plan: Plan
    optimal: bool
    bound: float
    cuts: int


@dataclass(frozen=True)
class _Group:
    """Interchangeable drones and the arcs of their shared graph."""

    drones: list[int]
    cells: IntArray  # positions in cand that the group can reach
    tail: IntArray  # arc tails: 0 = depot node, 1 + i = cells[i]
    head: IntArray
    time_s: FloatArray  # arc time: flight plus dwell at the head cell
    reach_s: FloatArray  # direct time start -> tail (0 at the depot node)
    home_s: FloatArray  # direct time head -> depot (0 at the depot node)


def _groups(problem: RoutingProblem, cand: IntArray) -> list[_Group]:
    allowed = reachable(problem)[:, cand]
    D = problem.distance_m
    cn = problem.cell_node(cand)
    dwell = problem.cells.dwell_s[cand]
    members: dict[tuple[float, float, float, float], list[int]] = {}
    for v, d in enumerate(problem.drones):
        members.setdefault((d.x_m, d.y_m, d.speed_mps, d.battery_s), []).append(v)
    out = []
    for (_, _, speed, battery), drones in members.items():
        start = 1 + drones[0]
        cells = np.flatnonzero(allowed[drones[0]]).astype(np.int64)
        if cells.size == 0:
            continue
        nodes = cn[cells]
        go_s = D[start, nodes] / speed + dwell[cells]  # start -> cell, dwell included
        back_s = D[nodes, 0] / speed  # cell -> depot
        pair_s = D[np.ix_(nodes, nodes)] / speed + dwell[cells][None, :]
        m = len(cells)
        ii, jj = np.nonzero(~np.eye(m, dtype=bool))
        # An arc that cannot be on any route (start -> tail -> head -> depot too long).
        fits = go_s[ii] + pair_s[ii, jj] + back_s[jj] <= battery * (1 + BATTERY_RTOL)
        ii, jj = ii[fits], jj[fits]
        idx = np.arange(m)
        tail = np.concatenate([np.zeros(m, np.int64), 1 + idx, 1 + ii])
        head = np.concatenate([1 + idx, np.zeros(m, np.int64), 1 + jj])
        out.append(
            _Group(
                drones=drones,
                cells=cells,
                tail=tail,
                head=head,
                time_s=np.concatenate([go_s, back_s, pair_s[ii, jj]]),
                reach_s=np.concatenate([np.zeros(m), go_s, go_s[ii]]),
                home_s=np.concatenate([back_s, np.zeros(m), back_s[jj]]),
            )
        )
    return out


class _Model:
    """The MIP's matrix, assembled from coordinate triplets."""

    def __init__(self) -> None:
        self.rows: list[IntArray] = []
        self.cols: list[IntArray] = []
        self.vals: list[FloatArray] = []
        self.lo: list[FloatArray] = []
        self.hi: list[FloatArray] = []
        self.n_rows = 0

    def add(
        self,
        rows: npt.ArrayLike,
        cols: npt.ArrayLike,
        vals: npt.ArrayLike,
        lo: npt.ArrayLike,
        hi: npt.ArrayLike,
    ) -> None:
        """Add ``len(lo)`` rows; ``rows`` are numbered from 0 within this block."""
        self.rows.append(np.asarray(rows, np.int64) + self.n_rows)
        self.cols.append(np.asarray(cols, np.int64))
        self.vals.append(np.asarray(vals, np.float64))
        self.lo.append(np.asarray(lo, np.float64))
        self.hi.append(np.asarray(hi, np.float64))
        self.n_rows += len(self.lo[-1])

    def constraint(self, n_vars: int) -> LinearConstraint:
        A = coo_matrix(
            (np.concatenate(self.vals), (np.concatenate(self.rows), np.concatenate(self.cols))),
            shape=(self.n_rows, n_vars),
        ).tocsr()
        return LinearConstraint(A, np.concatenate(self.lo), np.concatenate(self.hi))


def solve_exact(problem: RoutingProblem, time_limit_s: float = 120.0) -> ExactResult:
    """Solve a small routing problem to proven optimality.

    Parameters
    ----------
    problem : RoutingProblem
        Depot, drones and cells (a few drones, tens of reachable cells).
    time_limit_s : float
        Budget of all MIP solves together; when it runs out, the best plan found so far
        comes back with ``optimal=False`` and the solver's bound.

    Returns
    -------
    ExactResult
        The plan, whether it is proven optimal, and an upper bound on the optimum.

    Examples
    --------
    >>> from skyquery.routing.problem import Cells, Drone
    >>> p = RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, 25.0, 1.0),),
    ...                    Cells.from_columns(x_m=[10.0, 0.0], y_m=[0.0, 30.0], prize=[1, 5]))
    >>> r = solve_exact(p, time_limit_s=10)
    >>> r.plan.score, r.optimal
    (1.0, True)
    """
    params = ExactParams(time_limit_s=time_limit_s)
    t0 = time.perf_counter()
    k = len(problem.drones)
    if k == 0:
        return ExactResult(
            Plan((), 0.0, "exact", 0.0, reason="there are no drones to route"), True, 0.0, 0
        )
    cand, reason = candidate_cells(problem)
    groups = _groups(problem, cand) if reason is None else []
    if not groups:
        return ExactResult(_plan(problem, [[] for _ in range(k)], t0, reason), True, 0.0, 0)

    n = len(cand)
    prize = problem.cells.prize[cand]
    # Variables: per group, x (one per arc), then y (one per reachable cell), then f.
    offsets = []
    n_vars = 0
    for g in groups:
        a, c = len(g.tail), len(g.cells)
        offsets.append((n_vars, n_vars + a, n_vars + a + c))
        n_vars += 2 * a + c
    cost = np.zeros(n_vars)
    integrality = np.zeros(n_vars)
    upper = np.ones(n_vars)
    model = _Model()
    visit_cols: list[list[int]] = [[] for _ in range(n)]
    for g, (ox, oy, of) in zip(groups, offsets, strict=True):
        battery = problem.drones[g.drones[0]].battery_s * (1 + RELAX)
        a, c = len(g.tail), len(g.cells)
        arc = np.arange(a)
        w = g.time_s * (1 - RELAX)
        cost[oy : oy + c] = -prize[g.cells]
        integrality[ox:of] = 1
        upper[of : of + a] = battery
        for i, cell in enumerate(g.cells):
            visit_cols[int(cell)].append(oy + i)
        # In-degree and out-degree of each cell equal its visit variable.
        for ends in (g.head, g.tail):
            on = ends > 0
            model.add(
                np.concatenate([ends[on] - 1, np.arange(c)]),
                np.concatenate([ox + arc[on], oy + np.arange(c)]),
                np.concatenate([np.ones(int(on.sum())), -np.ones(c)]),
                np.zeros(c),
                np.zeros(c),
            )
        # At most m_g routes leave the depot node.
        out0 = arc[g.tail == 0]
        model.add(np.zeros(len(out0)), ox + out0, np.ones(len(out0)), [0.0], [len(g.drones)])
        # Flow bounds: f <= (battery - reach[tail]) x and f >= (w + home[head]) x.
        model.add(
            np.concatenate([arc, arc]),
            np.concatenate([of + arc, ox + arc]),
            np.concatenate([np.ones(a), -(battery - g.reach_s * (1 - RELAX))]),
            np.full(a, -np.inf),
            np.zeros(a),
        )
        model.add(
            np.concatenate([arc, arc]),
            np.concatenate([of + arc, ox + arc]),
            np.concatenate([np.ones(a), -(w + g.home_s * (1 - RELAX))]),
            np.zeros(a),
            np.full(a, np.inf),
        )
        # Conservation at each cell: flow in - arc times in - flow out = 0.
        inn, outn = g.head > 0, g.tail > 0
        model.add(
            np.concatenate([g.head[inn] - 1, g.head[inn] - 1, g.tail[outn] - 1]),
            np.concatenate([of + arc[inn], ox + arc[inn], of + arc[outn]]),
            np.concatenate([np.ones(int(inn.sum())), -w[inn], -np.ones(int(outn.sum()))]),
            np.zeros(c),
            np.zeros(c),
        )
        # A lone drone never visits two cells that no order fits into its route. (With
        # several drones in the group the two may lie on different routes.)
        if len(g.drones) > 1:
            continue
        go = g.reach_s[c : 2 * c]  # start -> cell (the cell -> depot arcs' reach)
        back = g.home_s[:c]
        d = problem.distance_m
        nodes = problem.cell_node(cand[g.cells])
        speed = problem.drones[g.drones[0]].speed_mps
        dwell = problem.cells.dwell_s[cand[g.cells]]
        pair = d[np.ix_(nodes, nodes)] / speed
        need = np.minimum(
            go[:, None] + pair + dwell[None, :] + back[None, :],
            go[None, :] + pair + dwell[:, None] + back[:, None],
        )
        pi, pj = np.nonzero(np.triu(need > battery * (1 + BATTERY_RTOL), 1))
        if len(pi):
            r = np.arange(len(pi))
            model.add(
                np.concatenate([r, r]),
                np.concatenate([oy + pi, oy + pj]),
                np.ones(2 * len(pi)),
                np.full(len(pi), -np.inf),
                np.ones(len(pi)),
            )
    shared = [cols for cols in visit_cols if len(cols) > 1]
    if shared:
        rr = np.concatenate([np.full(len(cols), i) for i, cols in enumerate(shared)])
        cc = np.concatenate([np.asarray(cols) for cols in shared])
        model.add(rr, cc, np.ones(len(cc)), np.full(len(shared), -np.inf), np.ones(len(shared)))

    cuts = 0
    best: list[list[int]] = [[] for _ in range(k)]
    best_score = 0.0
    bound = float(prize.sum())
    optimal = False
    for _ in range(MAX_ROUNDS):
        left = params.time_limit_s - (time.perf_counter() - t0)
        if left <= 0:
            break
        res = milp(
            cost,
            constraints=model.constraint(n_vars),
            integrality=integrality,
            bounds=Bounds(np.zeros(n_vars), upper),
            options={"time_limit": left, "mip_rel_gap": 0.0, "disp": False},
        )
        if getattr(res, "mip_dual_bound", None) is not None and np.isfinite(res.mip_dual_bound):
            bound = min(bound, -float(res.mip_dual_bound))
        if res.x is None:
            break
        x = np.rint(res.x).astype(np.int64)
        routes, bad = _read(problem, cand, groups, offsets, x)
        if not bad:
            score = float(sum(prize[r].sum() for r in routes))
            if score > best_score:
                best, best_score = routes, score
            optimal = res.status == 0
            break
        for gi, arcs in bad:
            ox = offsets[gi][0]
            model.add(
                np.zeros(len(arcs)),
                ox + np.asarray(arcs),
                np.ones(len(arcs)),
                [-np.inf],
                [len(arcs) - 1.0],
            )
            cuts += 1
    plan = _plan(problem, [cand[np.asarray(r, np.int64)].tolist() for r in best], t0, None)
    return ExactResult(plan, optimal, best_score if optimal else max(bound, best_score), cuts)


def _read(
    problem: RoutingProblem,
    cand: IntArray,
    groups: list[_Group],
    offsets: list[tuple[int, int, int]],
    x: IntArray,
) -> tuple[list[list[int]], list[tuple[int, list[int]]]]:
    """Routes per drone (positions in cand) and the arc sets that must be cut."""
    routes: list[list[int]] = [[] for _ in problem.drones]
    bad: list[tuple[int, list[int]]] = []
    for gi, (g, (ox, _, _)) in enumerate(zip(groups, offsets, strict=True)):
        used = np.flatnonzero(x[ox : ox + len(g.tail)] > 0)
        succ: dict[int, list[int]] = {}
        for a in used.tolist():
            succ.setdefault(int(g.tail[a]), []).append(int(a))
        seen: set[int] = set()
        for drone, first in zip(g.drones, succ.get(0, []), strict=False):
            path_arcs, cells = [first], []
            node = int(g.head[first])
            while node != 0:
                seen.add(node)
                cells.append(int(g.cells[node - 1]))
                nxt = succ[node][0]
                path_arcs.append(nxt)
                node = int(g.head[nxt])
            limit = problem.drones[drone].battery_s * (1 + BATTERY_RTOL)
            if problem.route_duration_s(drone, cand[np.asarray(cells, np.int64)]) > limit:
                bad.append((gi, path_arcs))
            routes[drone] = cells
        # A cycle of cells that misses the depot node.
        loose = [a for a in used if g.tail[a] > 0 and int(g.tail[a]) not in seen]
        if loose:
            bad.append((gi, [int(a) for a in loose]))
    return routes, bad


def _plan(problem: RoutingProblem, cells: list[list[int]], t0: float, reason: str | None) -> Plan:
    routes = []
    for v, visit in enumerate(cells):
        arr = np.asarray(visit, dtype=np.int64)
        routes.append(
            Route(v, arr, problem.route_duration_s(v, arr), float(problem.cells.prize[arr].sum()))
        )
    score = float(sum(r.prize for r in routes))
    return Plan(tuple(routes), score, "exact", time.perf_counter() - t0, reason=reason)
