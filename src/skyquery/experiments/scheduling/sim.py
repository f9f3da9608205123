"""The city-scale scheduling simulation (paper §6.3): drones, visits, re-routing, errors.

Set-up. Drones fly between the cells of the city grid (512 m cells) at 40 mph
(17.88 m/s) with a one-hour battery; each flight starts and ends at the depot in the
centre, where a drone recharges for ``recharge_s`` (30 min by default) before its next
flight. The camera sees 256 m x 256 m, so a 512 m cell is observed by sweeping it in two
parallel lanes 256 m apart: the sweep adds one lane and one lane change, ``(n - 1) *
(cell_m + fov_m)`` metres with ``n = cell_m / fov_m`` lanes, over flying straight through
the centre; that extra flight is the cell's dwell time (about 43 s). One visit observes
the cell's whole value at the middle of its sweep.

Observation. A visit of cell ``c`` at time ``t`` yields a ``counts`` row (the true parked
cars then) and a ``new`` row: on the first visit every car is new; afterwards, the cars that
arrived since the previous visit and are still there, ``min(arrivals(t_prev, t],
count(t))``, assuming that the cars that leave are the ones that came first. A flight's rows
reach the program when it lands (as in the real system, where video is uploaded at the pad).

Routing. Whenever a drone is charged and idle it is routed with
:func:`skyquery.routing.solve` on the current priorities (``Aggregate(rates, Priority)``
through the engine): the prizes are the priorities of the cells that are not on another
flying drone's route (those are excluded, including cells it has visited but not yet
delivered), pruned to the ``max_candidates`` largest (a flight visits far fewer). With no
prize to collect, the drone waits ``idle_wait_s`` and asks again. The engine's clock starts
one hour before the first take-off, so that every cell has some priority then.

Metric. Every ``eval_step_s`` the program's current estimate of each objective is compared
with the truth on the parking cells. The truth of an objective is what the same program
would output from the true counts observed continuously: the true count; ``open`` as the
true count above half the running maximum of the true count (``capacities`` =
``Aggregate(counts, Max)``); the total as the cars present at the start plus the arrivals
since. Errors before ``warmup_s`` are not counted (the forecast models learn online from
the drones' own observations only).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from skyquery.arrays import FloatArray, IntArray
from skyquery.errors import ParamError
from skyquery.experiments.scheduling.program import (
    OBJECTIVES,
    RATE_POWER,
    RATES,
    ForecastSetting,
    ScheduleProgram,
)
from skyquery.experiments.scheduling.truth import GroundTruth
from skyquery.routing import Cells, Drone, RouteParams, RoutingProblem, solve
from skyquery.routing.backends import DEFAULT_SOLVER

#: 40 mph in metres per second.
MPH40_MPS = 40 * 1609.344 / 3600
#: ForecastRates' default ``retire_span_s``: half a day, so that the empty visits that
#: retire a cell are not all from one night (docs/scheduling.md, "Probes").
RETIRE_SPAN_S = 43200.0
#: The estimates a simulation can score: the program's matrices, or ForecastRates' forecast.
ESTIMATES: tuple[str, ...] = ("latest", "forecast")

Progress = Callable[[float, float], None]


def _pos(name: str, v: float) -> None:
    if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
        raise ParamError(f"{name} must be a finite number > 0, got {v!r}")


@dataclass(frozen=True)
class ScheduleParams:
    """One simulation run.

    Parameters
    ----------
    n_drones : int
        Drones in the fleet (>= 1).
    sortie_every : int
        Time-sharing (>= 1): each drone flies one sortie in ``sortie_every`` and lends the
        others out, i.e. after a flight of ``D`` seconds and its recharge it waits
        ``(sortie_every - 1) * (D + recharge_s)`` more before its next take-off. One drone
        with ``sortie_every=2`` is a fleet of half a drone (:attr:`fleet`).
    rates : {"ForecastRates", "TTLRates", "TTLRates-retire", "ConstRates"}
        The rate operator whose priorities route the drones (``TTLRates-retire``:
        ``TTLRates`` with ForecastRates' ``retire_span_s``).
    objective : {"counts", "open", "total"}
        The matrix ``ForecastRates`` watches (its program version).
    estimates : tuple of {"latest", "forecast"}
        What to score: the program's current matrices (``latest``) and/or the forecast
        (``ForecastRates``' predictions).
    objectives : tuple of str
        Which objectives to score.
    duration_s : float or None
        Simulated time from the truth's start (None: all of it).
    speed_mps, battery_s, recharge_s : float
        Cruise speed (40 mph), battery (1 h), recharge time at the depot (30 min).
    fov_m : float
        Side of the camera's ground footprint (256 m).
    ttl : int
        ``TTLRates``' empty observations before a cell is retired.
    retire_span_s : float
        ForecastRates and TTLRates-retire: a cell that ``TTLRates`` retires stays in the
        rotation until its empty observations span this long (12 h; 0: retired as by
        ``TTLRates``).
    model : str
        ``ForecastRates``' model.
    model_params : object or None
        The model's ``*Params`` (``SimpleGaussianParams``: time-of-day bins, pooling, time
        zone); None: the defaults a program gets.
    horizon_s : float
        ``ForecastRates``' horizon.
    rate_power : float
        ForecastRates' routing rate is its variance per hour to this power, in (0, 1]
        (1/3: error-optimal for a random walk; 1: the variance as the engine gives it).
    per_objective : tuple of (str, ForecastSetting)
        Other ``ForecastRates`` settings (model, params, power) for some objectives; the
        others use ``model``, ``model_params`` and ``rate_power``. Also used for
        PredictOnly's forecasts.
    solver : str
        Routing back end.
    time_limit_s : float
        Routing search budget per take-off, seconds of wall clock (with
        ``route_iterations``: a cap that a normal search does not reach).
    route_iterations : int or None
        PyVRP's iteration budget per take-off (100: about 0.05 s on an unloaded core).
        An iteration budget makes a run reproducible: a wall-clock budget alone gives
        the search fewer iterations on a loaded machine, and the same run moved the
        drone ratios by a few per cent. None: the wall clock alone.
    max_candidates : int
        Cells offered to the router per take-off (largest priorities).
    eval_step_s, warmup_s : float
        Scoring interval, and the initial time that is not scored.
    idle_wait_s : float
        How long a drone with nothing to collect waits before asking again.
    seed : int
        Routing seed.
    """

    n_drones: int = 1
    sortie_every: int = 1
    rates: str = "TTLRates"
    objective: str = "counts"
    estimates: tuple[str, ...] = ("latest",)
    objectives: tuple[str, ...] = OBJECTIVES
    duration_s: float | None = None
    speed_mps: float = MPH40_MPS
    battery_s: float = 3600.0
    recharge_s: float = 1800.0
    fov_m: float = 256.0
    ttl: int = 2
    retire_span_s: float = RETIRE_SPAN_S
    model: str = "SimpleGaussian"
    model_params: object | None = None
    horizon_s: float = 3600.0
    rate_power: float = RATE_POWER
    per_objective: tuple[tuple[str, ForecastSetting], ...] = ()
    solver: str = DEFAULT_SOLVER
    time_limit_s: float = 1.0
    route_iterations: int | None = 100
    max_candidates: int = 150
    eval_step_s: float = 1800.0
    warmup_s: float = 86400.0
    idle_wait_s: float = 600.0
    seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.n_drones, bool) or not isinstance(self.n_drones, int):
            raise ParamError(f"n_drones must be an integer >= 1, got {self.n_drones!r}")
        if self.n_drones < 1:
            raise ParamError(f"n_drones must be an integer >= 1, got {self.n_drones!r}")
        if self.rates not in RATES:
            raise ParamError(f"rates must be one of {list(RATES)}, got {self.rates!r}")
        if self.objective not in OBJECTIVES:
            raise ParamError(f"objective must be one of {list(OBJECTIVES)}, got {self.objective!r}")
        bad = [e for e in self.estimates if e not in ESTIMATES]
        if bad or not self.estimates:
            raise ParamError(f"estimates must be among {list(ESTIMATES)}, got {self.estimates!r}")
        bad = [o for o in self.objectives if o not in OBJECTIVES]
        if bad or not self.objectives:
            raise ParamError(
                f"objectives must be among {list(OBJECTIVES)}, got {self.objectives!r}"
            )
        if self.duration_s is not None:
            _pos("duration_s", self.duration_s)
        for name in ("speed_mps", "battery_s", "fov_m", "horizon_s", "time_limit_s"):
            _pos(name, getattr(self, name))
        for name in ("eval_step_s", "idle_wait_s"):
            _pos(name, getattr(self, name))
        for name in ("recharge_s", "warmup_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ParamError(f"{name} must be a finite number >= 0, got {v!r}")
        if self.duration_s is not None and self.warmup_s >= self.duration_s:
            # Nothing would be scored, and every error would be NaN.
            raise ParamError(
                f"expected warmup_s shorter than duration_s ({self.duration_s:g} s), "
                f"got {self.warmup_s:g} s"
            )
        for name in ("ttl", "max_candidates", "sortie_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParamError(f"{name} must be an integer >= 1, got {v!r}")
        rp = self.rate_power
        if isinstance(rp, bool) or not (isinstance(rp, int | float) and 0 < rp <= 1):
            raise ParamError(f"rate_power must be a number in (0, 1], got {rp!r}")
        for item in self.per_objective:
            if not (
                isinstance(item, tuple)
                and len(item) == 2
                and item[0] in OBJECTIVES
                and isinstance(item[1], ForecastSetting)
            ):
                raise ParamError(
                    f"per_objective must hold (objective, ForecastSetting) pairs, got {item!r}"
                )
        rs = self.retire_span_s
        if isinstance(rs, bool) or not (isinstance(rs, int | float) and math.isfinite(rs)):
            raise ParamError(f"retire_span_s must be a number >= 0, got {rs!r}")
        if rs < 0:
            raise ParamError(f"retire_span_s must be a number >= 0, got {rs!r}")
        try:  # the routing settings are checked where they are defined
            RouteParams(self.solver, self.time_limit_s, self.seed, self.route_iterations)
        except ParamError as e:  # our name for RouteParams.max_iterations
            raise ParamError(str(e).replace("max_iterations", "route_iterations")) from None

    @property
    def fleet(self) -> float:
        """Drones' worth of flying: ``n_drones / sortie_every``."""
        return self.n_drones / self.sortie_every

    def dwell_s(self, cell_m: float) -> float:
        """Extra flight time of sweeping a ``cell_m`` cell with the ``fov_m`` camera."""
        lanes = max(1, math.ceil(cell_m / self.fov_m - 1e-9))
        return (lanes - 1) * (cell_m + self.fov_m) / self.speed_mps


@dataclass
class SimResult:
    """What one simulation produced.

    Attributes
    ----------
    params : ScheduleParams
    flight_drone, flight_takeoff_s, flight_land_s, flight_duration_s : arrays
        One entry per flight.
    visit_flight, visit_cell : int arrays; visit_t_s, visit_count, visit_new : float arrays
        One entry per visit (observation row).
    eval_t_s : array
        The scored times.
    errors : dict
        ``(estimate, objective) -> (E,)`` mean absolute error over the parking cells at
        each scored time.
    """

    params: ScheduleParams
    flight_drone: IntArray
    flight_takeoff_s: FloatArray
    flight_land_s: FloatArray
    flight_duration_s: FloatArray
    visit_flight: IntArray
    visit_cell: IntArray
    visit_t_s: FloatArray
    visit_count: FloatArray
    visit_new: FloatArray
    eval_t_s: FloatArray
    errors: dict[tuple[str, str], FloatArray] = field(default_factory=dict)

    def mae(self, estimate: str, objective: str) -> float:
        """The error averaged over the parking cells and the scored times."""
        key = (estimate, objective)
        if key not in self.errors:
            raise ParamError(f"expected a scored estimate among {sorted(self.errors)}, got {key}")
        e = self.errors[key]
        return float(e.mean()) if len(e) else float("nan")


def mean_abs_error(estimate: npt.ArrayLike, truth: npt.ArrayLike) -> FloatArray:
    """Per row (time), the mean over columns (cells) of ``|estimate - truth|``.

    Examples
    --------
    >>> mean_abs_error([[1.0, 2.0], [0.0, 0.0]], [[0.0, 4.0], [1.0, 1.0]]).tolist()
    [1.5, 1.0]
    """
    e = np.atleast_2d(np.asarray(estimate, np.float64))
    t = np.atleast_2d(np.asarray(truth, np.float64))
    if e.shape != t.shape:
        raise ParamError(f"estimate and truth must have one shape, got {e.shape} and {t.shape}")
    out: FloatArray = np.abs(e - t).mean(axis=1)
    return out


@dataclass
class _Flight:
    drone: int
    cells: IntArray
    t_s: FloatArray
    counts: FloatArray
    new: FloatArray


def simulate(
    truth: GroundTruth, params: ScheduleParams, on_progress: Progress | None = None
) -> SimResult:
    """Fly the fleet over the city and score the program's estimates.

    Parameters
    ----------
    truth : GroundTruth
        The city.
    params : ScheduleParams
        Fleet, policy and scoring.
    on_progress : callable, optional
        Called as ``on_progress(simulated_s, total_s)`` after each scored time.

    Returns
    -------
    SimResult
    """
    p = params
    grid = truth.grid
    start = float(truth.start_s)
    end = float(truth.end_s) if p.duration_s is None else min(truth.end_s, start + p.duration_s)
    if not end > start:
        raise ParamError(f"expected a truth that spans time, got {start} .. {end}")
    if p.warmup_s >= end - start:
        raise ParamError(
            f"expected warmup_s shorter than the run ({end - start:g} s), got {p.warmup_s:g} s"
        )
    depot = (float(truth.depot_xy_m[0]), float(truth.depot_xy_m[1]))
    cx, cy = grid.id_centre_m(np.arange(grid.n_cells))
    dwell = p.dwell_s(grid.cell_m)
    # The engine's clock starts an hour before the first take-off, so that every cell has
    # an hour of priority then and the drones leave at once instead of idling.
    program = ScheduleProgram(
        grid,
        start - 3600.0,
        ttl=p.ttl,
        retire_span_s=p.retire_span_s,
        model=p.model,
        horizon_s=p.horizon_s,
        rate_power=p.rate_power,
        model_params=p.model_params,
        per_objective=dict(p.per_objective),
        total_start_s=start,
    )
    parking = np.asarray(truth.cell_ids, np.int64)

    claimed = np.zeros(grid.n_cells, bool)
    last_visit = np.full(grid.n_cells, np.nan)
    flights: list[_Flight] = []
    f_take: list[float] = []
    f_land: list[float] = []
    f_dur: list[float] = []
    events: list[tuple[float, int, int, int]] = []  # (time, kind: 0 land 1 ready, drone, flight)
    for d in range(p.n_drones):
        heapq.heappush(events, (start, 1, d, -1))

    evals = np.arange(start, end + 1e-6, p.eval_step_s)
    v0 = truth.value(parking, start)
    runmax = np.zeros(len(parking))
    scored_t: list[float] = []
    pairs = [(e, o) for e in p.estimates for o in p.objectives]
    errs: dict[tuple[str, str], list[float]] = {k: [] for k in pairs}
    n_route = 0

    def score(tau: float) -> None:
        nonlocal runmax
        true_counts = truth.value(parking, tau)
        runmax = np.maximum(runmax, true_counts)
        if tau < start + p.warmup_s:
            return
        true = {
            "counts": true_counts,
            "open": (true_counts > runmax / 2).astype(np.float64),
            "total": v0 + truth.new_cars(parking, start, tau),
        }
        scored_t.append(tau)
        for est, obj in pairs:
            if est == "latest":
                guess = program.outputs().latest(obj)[parking]
            else:
                guess = program.predicted(obj, tau)[parking]
            errs[(est, obj)].append(float(mean_abs_error(guess, true[obj])[0]))

    def take_off(d: int, now: float) -> None:
        nonlocal n_route
        prize = program.priorities(p.rates, now, p.objective)
        prize[claimed] = 0.0
        cand = np.flatnonzero(prize > 0)
        if len(cand) > p.max_candidates:
            cand = cand[np.argsort(-prize[cand], kind="stable")[: p.max_candidates]]
        route_cells = np.zeros(0, np.int64)
        duration = 0.0
        if len(cand):
            problem = RoutingProblem(
                depot_xy_m=depot,
                drones=(Drone(f"d{d}", depot[0], depot[1], p.battery_s, p.speed_mps),),
                cells=Cells.from_columns(
                    ids=cand, x_m=cx[cand], y_m=cy[cand], prize=prize[cand], dwell_s=dwell
                ),
            )
            plan = solve(
                problem,
                p.solver,
                p.time_limit_s,
                seed=(p.seed + n_route) % 2**31,
                max_iterations=p.route_iterations,
            )
            n_route += 1
            route = plan.routes[0]
            route_cells = cand[route.cells]
            duration = route.duration_s
        if len(route_cells) == 0:
            heapq.heappush(events, (now + p.idle_wait_s, 1, d, -1))
            return
        xs = np.concatenate([[depot[0]], cx[route_cells]])
        ys = np.concatenate([[depot[1]], cy[route_cells]])
        leg_s = np.hypot(np.diff(xs), np.diff(ys)) / p.speed_mps
        arrive = now + np.cumsum(leg_s) + dwell * np.arange(len(route_cells))
        t_obs = arrive + dwell / 2
        counts = truth.value(route_cells, t_obs)
        prev = last_visit[route_cells]
        seen = np.isfinite(prev)
        arrivals = truth.new_cars(route_cells, np.where(seen, prev, t_obs), t_obs)
        new = np.where(seen, np.minimum(arrivals, counts), counts)
        last_visit[route_cells] = t_obs
        claimed[route_cells] = True
        flights.append(_Flight(d, route_cells, t_obs, counts, new))
        f_take.append(now)
        f_land.append(now + duration)
        f_dur.append(duration)
        heapq.heappush(events, (now + duration, 0, d, len(flights) - 1))

    k_eval = 0
    while events:
        t_ev, kind, d, fi = events[0]
        while k_eval < len(evals) and evals[k_eval] < min(t_ev, end + 1.0):
            score(float(evals[k_eval]))
            k_eval += 1
            if on_progress is not None:
                on_progress(min(float(evals[k_eval - 1]) - start, end - start), end - start)
        if t_ev > end:
            break
        heapq.heappop(events)
        if kind == 0:
            fl = flights[fi]
            program.deliver(fl.cells, fl.t_s, fl.counts, fl.new)
            claimed[fl.cells] = False
            # Time-sharing: the sorties lent out last as long as this one and its recharge.
            lent_s = (p.sortie_every - 1) * (f_dur[fi] + p.recharge_s)
            heapq.heappush(events, (t_ev + p.recharge_s + lent_s, 1, d, -1))
        else:
            take_off(d, t_ev)
    while k_eval < len(evals):
        score(float(evals[k_eval]))
        k_eval += 1
    if on_progress is not None:
        on_progress(end - start, end - start)

    def cat_i(parts: list[IntArray]) -> IntArray:
        return np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)

    def cat_f(parts: list[FloatArray]) -> FloatArray:
        return np.concatenate(parts).astype(np.float64) if parts else np.zeros(0)

    return SimResult(
        params=p,
        flight_drone=np.asarray([f.drone for f in flights], np.int64),
        flight_takeoff_s=np.asarray(f_take, np.float64),
        flight_land_s=np.asarray(f_land, np.float64),
        flight_duration_s=np.asarray(f_dur, np.float64),
        visit_flight=cat_i([np.full(len(f.cells), k, np.int64) for k, f in enumerate(flights)]),
        visit_cell=cat_i([f.cells for f in flights]),
        visit_t_s=cat_f([f.t_s for f in flights]),
        visit_count=cat_f([f.counts for f in flights]),
        visit_new=cat_f([f.new for f in flights]),
        eval_t_s=np.asarray(scored_t, np.float64),
        errors={k: np.asarray(v, np.float64) for k, v in errs.items()},
    )
