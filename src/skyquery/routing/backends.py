"""The table of routing back ends that :func:`skyquery.routing.solve.solve` may name.

One row per back end: its name, the function that solves a :class:`ScaledProblem`, and a
one-line doc. Every back end has the same signature, :data:`Backend`; adding one is one
new module (or function) plus one row in :data:`BACKENDS`. :class:`RouteParams`,
:func:`~skyquery.routing.solve.solve`, :data:`SOLVERS` and ``skyquery route --solver``
all read this table. How the back ends were tuned: ``docs/routing.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from skyquery.errors import ParamError
from skyquery.routing.scaled import ScaledProblem

#: The longest search :func:`solve` accepts (a day): a longer budget is a typo, and "best"
#: would hold the caller that long even on a tiny instance (PyVRP searches to its limit).
MAX_TIME_LIMIT_S = 86400.0

#: PyVRP's late-acceptance history for short budgets (its default is 300), tuned on the
#: tune split of ``bench/route_sizes.py``; pass it as ``solve(..., history_length=...)``.
SHORT_HISTORY = 30

#: Share of the ``"best"`` solver's budget that PyVRP gets; OR-Tools has the rest.
BEST_PYVRP_SHARE = 0.8

#: Per drone, the visited candidate cells (0-based positions among the scaled cells), in order.
Routes = list[list[int]]

#: A back end: ``(scaled, params, started_s, initial) -> route sets``. ``started_s`` is
#: the ``time.perf_counter()`` at which :func:`solve` began (its time limit counts from
#: there); ``initial`` is a warm start (per drone, candidate positions in order, fitting
#: every battery in integer time) or None. The result maps the name of the search that
#: made each route set to the routes; :func:`solve` checks each in float64 and keeps the
#: highest score (ties: the first).
Backend = Callable[[ScaledProblem, "RouteParams", float, Routes | None], dict[str, Routes]]


@dataclass(frozen=True)
class BackendEntry:
    """One row of :data:`BACKENDS`: the back end and its one-line doc."""

    run: Backend
    doc: str


#: The one default back end of :func:`solve`, ``skyquery route`` and the scheduler: PyVRP
#: meets every target of ``bench/route.py`` (as ``best`` does), and with an iteration
#: budget its plan is the same on any machine and load, which ``best`` (a split of the
#: wall-clock budget) and OR-Tools under a time limit are not.
DEFAULT_SOLVER = "pyvrp"


@dataclass(frozen=True)
class RouteParams:
    """How :func:`solve` runs.

    Parameters
    ----------
    solver : str
        The back end, a name in :data:`BACKENDS` (``"ortools"``, ``"pyvrp"``, ``"best"``);
        ``"best"`` runs PyVRP for 80 % of the time, then OR-Tools from PyVRP's routes,
        and keeps the higher score.
    time_limit_s : float
        Wall-clock budget of the search (> 0).
    seed : int
        Random seed of the search (PyVRP; OR-Tools is deterministic).
    max_iterations : int or None
        PyVRP only: stop after this many iterations of its search (or at ``time_limit_s``,
        whichever comes first). With a generous time limit the plan is then the same on a
        fast or a loaded machine; a wall-clock budget alone is not reproducible.
    history_length : int or None
        PyVRP and ``"best"``: the late-acceptance history of PyVRP's iterated local search
        (a candidate is accepted when it beats the solution this many iterations back).
        None keeps PyVRP's default (300). A short history converges sooner, which pays on
        budgets of a few thousand iterations: ``SHORT_HISTORY`` was tuned on the
        scheduler-sized instances of ``bench/route_sizes.py`` (``docs/routing_sizes.md``).
    """

    solver: str = DEFAULT_SOLVER
    time_limit_s: float = 1.0
    seed: int = 0
    max_iterations: int | None = None
    history_length: int | None = None

    def __post_init__(self) -> None:
        if self.solver not in BACKENDS:
            raise ParamError(f"solver must be one of {', '.join(BACKENDS)}, got {self.solver!r}")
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
        h = self.history_length
        if h is not None:
            if isinstance(h, bool) or not isinstance(h, int) or h < 1:
                raise ParamError(f"history_length must be an integer >= 1 or None, got {h!r}")
            if self.solver not in ("pyvrp", "best"):
                raise ParamError(
                    f"history_length applies to the pyvrp and best solvers only, got solver "
                    f"{self.solver!r}"
                )


# Each back end imports its solver lazily: each pulls in a large native library.


def ortools(
    scaled: ScaledProblem, params: RouteParams, started_s: float, initial: Routes | None
) -> dict[str, Routes]:
    """OR-Tools: multi-start first solutions (or the warm start), then guided local search."""
    from skyquery.routing.solve_ortools import solve_ortools

    return {"ortools": solve_ortools(scaled, params.time_limit_s, params.seed, initial=initial)}


def pyvrp(
    scaled: ScaledProblem, params: RouteParams, started_s: float, initial: Routes | None
) -> dict[str, Routes]:
    """PyVRP: prize-collecting iterated local search (with an optional iteration budget),
    from the warm start when there is one."""
    from skyquery.routing.solve_pyvrp import solve_pyvrp

    routes = solve_pyvrp(
        scaled,
        params.time_limit_s,
        params.seed,
        params.max_iterations,
        initial=initial,
        history_length=params.history_length,
    )
    return {"pyvrp": routes}


def best(
    scaled: ScaledProblem, params: RouteParams, started_s: float, initial: Routes | None
) -> dict[str, Routes]:
    """PyVRP for ``BEST_PYVRP_SHARE`` of the budget (from the warm start when there is
    one), then OR-Tools from PyVRP's routes.

    Both route sets come back, OR-Tools' first (a tie keeps OR-Tools, the paper's solver).
    Why PyVRP goes first and gets most of the budget: ``docs/routing.md``.
    """
    from skyquery.routing.solve_ortools import solve_ortools
    from skyquery.routing.solve_pyvrp import solve_pyvrp

    limit_s = params.time_limit_s
    first = solve_pyvrp(
        scaled,
        limit_s * BEST_PYVRP_SHARE,
        params.seed,
        initial=initial,
        history_length=params.history_length,
    )
    left = max(limit_s - (time.perf_counter() - started_s), limit_s / 20)
    return {"ortools": solve_ortools(scaled, left, params.seed, initial=first), "pyvrp": first}


#: The routing back ends, by name: what ``solve(problem, name)`` and ``--solver`` accept.
BACKENDS: dict[str, BackendEntry] = {
    "ortools": BackendEntry(
        ortools, "OR-Tools (the paper's): guided local search from a few starts"
    ),
    "pyvrp": BackendEntry(pyvrp, "PyVRP: prize-collecting iterated local search"),
    "best": BackendEntry(best, "PyVRP, then OR-Tools from its routes, keeping the higher score"),
}

#: Solver names accepted by :func:`solve`, in table order.
SOLVERS: tuple[str, ...] = tuple(BACKENDS)
