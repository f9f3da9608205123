"""Re-planning rounds: the scheduler's candidate cut, and the next round's moved priorities.

Between two plans of the same drone the priorities move: time passes and the rates are
re-estimated from the observations that landed, and another drone that takes off
meanwhile claims some cells. :func:`moved` makes that next round from a problem, seeded
and deterministic, so that a benchmark can re-plan from the previous plan (a warm start,
``solve(..., initial=plan_cell_ids(problem, plan))``) and from scratch on the same input.
:func:`top_cells` is the scheduler's cut of a round to its ``max_candidates`` largest
priorities.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from skyquery.errors import ParamError
from skyquery.routing.problem import RoutingProblem


@dataclass(frozen=True)
class MoveParams:
    """How :func:`moved` changes a round.

    Parameters
    ----------
    prize_sigma : float
        Each prize is multiplied by ``exp(N(0, prize_sigma))`` (>= 0): the re-estimated rate.
    claimed_fraction : float
        Share of the unclaimed cells, drawn at random, that another drone claims, in [0, 1).
    """

    prize_sigma: float = 0.15
    claimed_fraction: float = 0.1

    def __post_init__(self) -> None:
        s = self.prize_sigma
        if isinstance(s, bool) or not isinstance(s, int | float) or not math.isfinite(s) or s < 0:
            raise ParamError(f"prize_sigma must be a finite number >= 0, got {s!r}")
        f = self.claimed_fraction
        if isinstance(f, bool) or not isinstance(f, int | float) or not 0 <= f < 1:
            raise ParamError(f"claimed_fraction must be a number in [0, 1), got {f!r}")


def top_cells(problem: RoutingProblem, n: int) -> RoutingProblem:
    """The problem cut to its ``n`` largest prizes (ties: the earlier cell), in cell order.

    This is the scheduler's ``max_candidates``: it offers the router the cells with the
    largest priorities. Claimed cells that survive the cut stay claimed.

    Examples
    --------
    >>> from skyquery.routing.problem import Cells, Drone
    >>> p = RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, 9.0, 1.0),),
    ...                    Cells.from_columns(x_m=[1, 2, 3], y_m=[0, 0, 0], prize=[2, 5, 2]))
    >>> top_cells(p, 2).cells.ids.tolist()
    [0, 1]
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ParamError(f"n must be an integer >= 1, got {n!r}")
    order = np.argsort(-problem.cells.prize, kind="stable")[:n]
    keep = np.sort(order)
    cells = problem.cells[keep]
    kept = set(cells.ids.tolist())
    return RoutingProblem(
        problem.depot_xy_m,
        problem.drones,
        cells,
        problem.metric,
        tuple(c for c in problem.claimed_ids if c in kept),
    )


def moved(problem: RoutingProblem, seed: int, params: MoveParams | None = None) -> RoutingProblem:
    """The next round of ``problem``: prizes re-drawn around their values, some cells claimed.

    The same ``seed`` gives the same round (NumPy's default generator).

    Examples
    --------
    >>> from skyquery.routing.problem import Cells, Drone
    >>> p = RoutingProblem((0.0, 0.0), (Drone("d", 0.0, 0.0, 9.0, 1.0),),
    ...                    Cells.from_columns(x_m=[1, 2], y_m=[0, 0], prize=[2, 5]))
    >>> q = moved(p, 0, MoveParams(prize_sigma=0.0, claimed_fraction=0.5))
    >>> q.cells.prize.tolist(), len(q.claimed_ids)
    ([2.0, 5.0], 1)
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParamError(f"seed must be a non-negative integer, got {seed!r}")
    mp = params if params is not None else MoveParams()
    rng = np.random.default_rng(seed)
    c = problem.cells
    prize = c.prize * np.exp(rng.normal(0.0, mp.prize_sigma, len(c)))
    free = np.flatnonzero(~np.isin(c.ids, np.asarray(problem.claimed_ids, dtype=np.int64)))
    n_claim = round(mp.claimed_fraction * len(free))
    newly = rng.choice(free, n_claim, replace=False) if n_claim else np.zeros(0, np.int64)
    claimed = sorted({*problem.claimed_ids, *c.ids[newly].tolist()})
    cells = type(c)(ids=c.ids, x_m=c.x_m, y_m=c.y_m, prize=prize, dwell_s=c.dwell_s)
    return RoutingProblem(
        problem.depot_xy_m, problem.drones, cells, problem.metric, tuple(int(i) for i in claimed)
    )
