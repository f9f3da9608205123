"""The scheduling program over a simulation's observations, and the policies' rates.

The paper's scheduling program (``examples/programs/scheduling.sky``) is::

    parked = Select(Merge(stopped), duration>120)
    counts = ToMatrix(parked, Count)
    capacities = Aggregate(counts, Max)
    open = counts > capacities/2
    new = ToMatrix(parked, CountNew)
    total = Aggregate(new, Sum)

Detection and tracking are not part of this experiment, so everything up to the two
``ToMatrix`` calls is replaced by what a drone sees: each visit of a cell is one row
``(i, j, t, value)`` of ``counts`` (the true parked cars then) and one of ``new`` (the cars
not seen at the previous visit, see :mod:`skyquery.experiments.scheduling.sim`). The program
file is parsed and planned, and those rows are bound to its ``counts`` and ``new``
(:mod:`skyquery.experiments.scheduling.planned`); its lines below them (``capacities``,
``open``, ``total``) run as the planned engine operators, in a
:class:`~skyquery.engine.context.BatchContext` whose ``now_t`` is the simulated time. Each
policy then applies its rates, as the engine's operator classes with the settings a program
line cannot spell (a forecasting model's ``*Params``):

* ``TTLRates(counts, ttl)``, ``ConstRates()`` or ``ForecastRates(x, model)`` on the
  objective's matrix ``x``;
* ``Aggregate(rates, Priority)``, which resets a cell at its latest visit. The visits reach it
  as frame footprints (:class:`VisitFootprints`).

Two small pieces run outside the engine and are written here: the *running total* that
``ForecastRates`` watches for the total-cars objective (``Aggregate(new, Sum)`` as of each
visit: the engine's ``Aggregate`` gives only the current, static total), and the fallback
rate of a cell that ``ForecastRates`` has no forecast for yet (never visited; for ``open``
also a cell where no car has been seen, which has no capacity yet): the largest
forecast rate of any cell, so that unknown cells are explored first, and a floor of
:data:`RATE_FLOOR` times that largest rate on the cells ``TTLRates`` keeps, so that a
variance of zero fitted from a few visits never retires a parking cell for ever.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.special import ndtr

from skyquery.arrays import FloatArray, IntArray
from skyquery.engine.context import BatchContext, MemoryContext
from skyquery.engine.dataframes import Detections, Footprints, Matrix
from skyquery.engine.forecast.arrivals import Arrivals, ArrivalsParams
from skyquery.engine.ops.aggregate import Aggregate, AggregateParams
from skyquery.engine.ops.arith import Arithmetic, ArithmeticParams
from skyquery.engine.ops.rates import (
    ConstRates,
    ConstRatesParams,
    ForecastRates,
    ForecastRatesParams,
    TTLRates,
    TTLRatesParams,
)
from skyquery.errors import ParamError
from skyquery.experiments.scheduling.planned import BOUND, BoundProgram, scheduling_plan
from skyquery.geo.grid import Grid

#: The three objectives (the program's starred matrices, names of ``scheduling.sky``).
OBJECTIVES: tuple[str, ...] = ("counts", "open", "total")
#: The program's names the simulation reads besides the bound ones.
OUTPUTS: tuple[str, ...] = ("capacities", "open", "total")
#: ``TTLRates`` with ForecastRates' retirement rule (a symmetric baseline, issue 22): a
#: cell is retired only once its empty observations span ``retire_span_s``.
TTL_RETIRE = "TTLRates-retire"
#: The rate operators a simulation can route by.
RATES: tuple[str, ...] = ("ForecastRates", "TTLRates", TTL_RETIRE, "ConstRates")
#: ForecastRates' floor, relative to the largest rate, on cells that TTLRates keeps.
RATE_FLOOR = 1e-3
#: The default power applied to ForecastRates' variance rate (see :meth:`ScheduleProgram.rates`).
RATE_POWER = 1.0 / 3.0
#: How a ForecastSetting turns variances into rates (see ForecastSetting).
PRIZES: tuple[str, ...] = ("rate", "level", "excess")
#: The one pseudo-flight that carries every visit footprint.
VISITS_FLIGHT = "visits"
#: The total objective's censoring-aware model (:class:`~skyquery.engine.forecast.Arrivals`):
#: it reads two matrices, ``new`` and ``counts``, so it is not a ``ForecastRates`` model.
ARRIVALS = "Arrivals"
#: Where an objective's forecast may come from instead of its own matrix.
SOURCES: tuple[str, ...] = ("counts",)


@dataclass(frozen=True)
class ForecastSetting:
    """``ForecastRates``' settings for one objective of the program.

    Parameters
    ----------
    model : str
        The forecasting model (``SimpleGaussian``, ``MeanRevert``, ``TwoState``, ...).
    model_params : object or None
        The model's ``*Params`` (None: its defaults, as a program gets them).
    rate_power : float
        The routing rate is the variance per hour to this power, in (0, 1].
    prize : {"rate", "level"}
        ``rate``: the rate is ``(var / (tau + h) per hour) ** rate_power``, so that the
        priority (rate x tau) grows with the time since the visit as for a random walk;
        ``level``: the rate is ``var ** rate_power / (tau + h)`` (hours), so that the
        priority is about ``var ** rate_power`` itself, the forecast's uncertainty now
        (for models whose variance saturates, like ``MeanRevert``).
    route_model : str or None
        Another model whose variance gives the rates (the program then holds two
        ``ForecastRates`` lines: ``rates, _ = ForecastRates(x, route_model)`` routes and
        ``_, x_hat = ForecastRates(x, model)`` reports); None: ``model`` gives both.
    route_params : object or None
        ``route_model``'s ``*Params``.
    source : {"counts"} or None
        ``open`` only: forecast ``open`` from the counts' forecast,
        ``ForecastRates(counts, model) > capacities/2``, and, without a ``route_model``,
        route by the probability that this is wrong (``min(p, 1 - p)``,
        ``p = P(count > capacity/2)`` under a Gaussian of the counts' forecast mean and
        variance); a ``route_model`` routes by its variance of ``open``'s own 0/1 matrix.
        None: forecast from ``open``'s own 0/1 matrix.
        ``model`` may also be :data:`ARRIVALS` (``total`` only): the censoring-aware
        arrivals estimate of :class:`~skyquery.engine.forecast.Arrivals`, whose
        ``model_params`` are ``ArrivalsParams``.
    """

    model: str = "SimpleGaussian"
    model_params: object | None = None
    rate_power: float = RATE_POWER
    prize: str = "rate"
    route_model: str | None = None
    route_params: object | None = None
    source: str | None = None

    def __post_init__(self) -> None:
        rp = self.rate_power
        if isinstance(rp, bool) or not (isinstance(rp, int | float) and 0 < rp <= 1):
            raise ParamError(f"rate_power must be a number in (0, 1], got {rp!r}")
        if self.model != ARRIVALS:
            ForecastRatesParams(model=self.model)  # an unknown model name fails here
        if self.source is not None and self.source not in SOURCES:
            raise ParamError(f"source must be one of {list(SOURCES)} or None, got {self.source!r}")
        if self.route_model is not None:
            ForecastRatesParams(model=self.route_model)
        if self.prize not in PRIZES:
            raise ParamError(f"prize must be one of {list(PRIZES)}, got {self.prize!r}")


@dataclass
class VisitFootprints:
    """A :class:`~skyquery.engine.context.FootprintIndex` over the cells' latest visits.

    Each visited cell is one footprint, the cell's square, at the time of its latest visit
    whose flight has landed. ``Aggregate(.., Priority)`` only uses each cell's latest
    covering frame, so this table is equivalent to the flights' full frame footprints and
    keeps the engine's point-in-polygon test at one polygon per cell.
    """

    grid: Grid
    last_t: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        self.last_t = np.full(self.grid.n_cells, -np.inf)

    def footprints(self, flight_ids: Sequence[str]) -> Footprints:
        """One footprint per visited cell (only for the :data:`VISITS_FLIGHT` flight)."""
        if VISITS_FLIGHT not in flight_ids:
            return Footprints.empty()
        cid = np.flatnonzero(np.isfinite(self.last_t)).astype(np.int64)
        polys = np.asarray(self.grid.cell_polygons(cid), dtype=object).reshape(-1)
        return Footprints(
            np.full(len(cid), VISITS_FLIGHT, dtype=object), cid, self.last_t[cid], polys
        )


@dataclass(frozen=True)
class ProgramOutputs:
    """The program's matrices at one time (``counts``, ``open``, ``new`` time-varying)."""

    counts: Matrix
    capacities: Matrix
    open: Matrix
    new: Matrix
    total: Matrix
    running_total: Matrix

    def operand(self, objective: str) -> Matrix:
        """The time-varying matrix that ``ForecastRates`` watches for ``objective``."""
        return {"counts": self.counts, "open": self.open, "total": self.running_total}[objective]

    def latest(self, objective: str) -> FloatArray:
        """The program's current value of the objective on every cell (0 where unseen)."""
        m = {"counts": self.counts, "open": self.open, "total": self.total}[objective]
        return m.to_dense(fill=0.0).reshape(-1)


class ScheduleProgram:
    """The scheduling program over the observations delivered so far.

    Parameters
    ----------
    grid : Grid
        The city grid (the engine's project grid: its bounds are the context's bounds).
    start_s : float
        The simulation start (a never-visited cell accumulates priority from here).
    ttl : int
        ``TTLRates``' empty observations before a cell is retired.
    retire_span_s : float
        ``ForecastRates`` and ``TTLRates-retire``: a cell that ``TTLRates`` retires stays
        in the rotation until its empty observations span at least this long (0: as
        ``TTLRates``). See :meth:`rates`.
    model : str
        ``ForecastRates``' forecasting model.
    horizon_s : float
        ``ForecastRates``' horizon.
    rate_power : float
        The routing rate of a cell is ``(variance per hour) ** rate_power`` (1: the
        variance itself, as the engine gives it; 1/3, the default: the error-optimal visit
        rate of a random walk, see :meth:`rates`).
    model_params : object, optional
        The forecasting model's ``*Params`` (e.g. ``SimpleGaussianParams``); None: its
        defaults, as a program gets them.
    per_objective : mapping, optional
        ``objective -> ForecastSetting``: another model, its params or ``rate_power`` for
        that objective's ``ForecastRates`` (the others use ``model``, ``model_params`` and
        ``rate_power``).
    total_start_s : float, optional
        When the total starts counting (the cars parked then count as arrivals); the
        ``Arrivals`` model imputes each cell's arrivals from then to its first visit.
        None: ``start_s``.
    """

    def __init__(
        self,
        grid: Grid,
        start_s: float,
        *,
        ttl: int,
        retire_span_s: float = 0.0,
        model: str,
        horizon_s: float,
        rate_power: float = RATE_POWER,
        model_params: object | None = None,
        per_objective: Mapping[str, ForecastSetting] | None = None,
        total_start_s: float | None = None,
    ) -> None:
        settings = dict(per_objective or {})
        bad = [o for o in settings if o not in OBJECTIVES]
        if bad:
            raise ParamError(f"per_objective keys must be among {list(OBJECTIVES)}, got {bad!r}")
        # ForecastSetting checks rate_power (and the model name).
        default = ForecastSetting(model, model_params, float(rate_power))
        #: The ForecastRates settings of each objective.
        self.settings = {o: settings.get(o, default) for o in OBJECTIVES}
        for o, f in self.settings.items():
            if f.model == ARRIVALS and o != "total":
                raise ParamError(f"the {ARRIVALS} model estimates the total only, got it for {o!r}")
            if f.source is not None and o != "open":
                raise ParamError(f"source='counts' forecasts open only, got it for {o!r}")
        self.horizon_s = float(horizon_s)
        self.grid = grid
        self.start_s = float(start_s)
        self.total_start_s = self.start_s if total_start_s is None else float(total_start_s)
        self.visits = VisitFootprints(grid)
        self._ctx = MemoryContext.from_tables(
            Detections.empty(), Footprints.empty(), bounds_m=grid.bounds_m
        )
        self._ctx.footprints = self.visits
        self._cell: list[IntArray] = []
        self._t: list[FloatArray] = []
        self._count: list[FloatArray] = []
        self._new: list[FloatArray] = []
        self._outputs: ProgramOutputs | None = None
        self._ttl = TTLRates(TTLRatesParams(ttl=ttl))
        if not (np.isfinite(retire_span_s) and retire_span_s >= 0):
            raise ParamError(f"retire_span_s must be a number >= 0, got {retire_span_s!r}")
        self.retire_span_s = float(retire_span_s)
        self._const = ConstRates(ConstRatesParams(cell=grid.cell_m))
        self._forecast = {
            o: ForecastRates(
                ForecastRatesParams(model=f.model, horizon_s=horizon_s), f.model_params
            )
            for o, f in self.settings.items()
            if f.model != ARRIVALS
        }
        self._arrivals: Arrivals | None = None
        self._route = {
            o: ForecastRates(
                ForecastRatesParams(model=f.route_model, horizon_s=horizon_s), f.route_params
            )
            for o, f in self.settings.items()
            if f.route_model is not None
        }
        #: scheduling.sky, planned at the grid's cell, run on the bound observations.
        self.program = BoundProgram(scheduling_plan(grid.cell_m), BOUND, (*OBJECTIVES, *OUTPUTS))
        self._priority = Aggregate(AggregateParams("Priority"))
        self._half = Arithmetic(ArithmeticParams("/", right=2.0))
        self._mul = Arithmetic(ArithmeticParams("*"))

    # ------------------------------------------------------------------ input
    def deliver(
        self, cell_ids: IntArray, t_s: FloatArray, counts: FloatArray, new: FloatArray
    ) -> None:
        """Add one landed flight's observation rows (one per visited cell)."""
        if not (len(cell_ids) == len(t_s) == len(counts) == len(new)):
            raise ParamError("a flight's observation columns must have equal lengths")
        if len(cell_ids) == 0:
            return
        self._cell.append(np.asarray(cell_ids, np.int64))
        self._t.append(np.asarray(t_s, np.float64))
        self._count.append(np.asarray(counts, np.float64))
        self._new.append(np.asarray(new, np.float64))
        np.maximum.at(self.visits.last_t, np.asarray(cell_ids, np.int64), np.asarray(t_s))
        self._outputs = None
        self._arrivals = None

    @property
    def n_rows(self) -> int:
        """Observation rows delivered so far."""
        return int(sum(len(c) for c in self._cell))

    # ------------------------------------------------------------------ engine
    def context(self, now_s: float) -> BatchContext:
        """The batch context the operators see at simulated time ``now_s``."""
        return BatchContext(
            self._ctx, (VISITS_FLIGHT,), (), now_t=float(now_s), start_t=self.start_s
        )

    def _matrix(self, values: list[FloatArray]) -> Matrix:
        if not self._cell:
            return Matrix.empty(self.grid)
        cid = np.concatenate(self._cell)
        i, j = np.divmod(cid, self.grid.n_cols)
        return Matrix(self.grid, i, j, np.concatenate(self._t), np.concatenate(values))

    def outputs(self) -> ProgramOutputs:
        """``counts``, ``capacities``, ``open``, ``new``, ``total`` and the running total."""
        if self._outputs is not None:
            return self._outputs
        ctx = self.context(self.start_s)  # these operators do not depend on the time
        counts = self._matrix(self._count)
        new = self._matrix(self._new)
        out = self.program.run(ctx, {"counts": counts, "new": new}, OUTPUTS)
        self._outputs = ProgramOutputs(
            counts,
            _matrix(out["capacities"]),
            _matrix(out["open"]),
            new,
            _matrix(out["total"]),
            running_total(new),
        )
        return self._outputs

    def forecast(self, objective: str, now_s: float) -> tuple[Matrix, Matrix]:
        """``ForecastRates`` on the objective's matrix at ``now_s``: (rates, predictions)."""
        if objective not in OBJECTIVES:
            raise ParamError(f"objective must be one of {list(OBJECTIVES)}, got {objective!r}")
        setting = self.settings[objective]
        if setting.model == ARRIVALS:
            return self._arrivals_forecast(now_s)
        if setting.source == "counts":
            return self._open_from_counts(now_s)
        op = self._forecast[objective]
        return op.run(self.context(now_s), self.outputs().operand(objective))

    def _arrivals_forecast(self, now_s: float) -> tuple[Matrix, Matrix]:
        """The total from :class:`Arrivals` on the visits: (variance an hour ahead, mean)."""
        if self._arrivals is None:
            params = self.settings["total"].model_params
            if params is not None and not isinstance(params, ArrivalsParams):
                raise ParamError(f"expected ArrivalsParams for the total, got {params!r}")
            model = Arrivals(params)
            if self._cell:
                model.fit(
                    np.concatenate(self._t),
                    np.concatenate(self._cell),
                    np.concatenate(self._count),
                    np.concatenate(self._new),
                    start_s=self.total_start_s,
                )
            self._arrivals = model
        fit = self._arrivals.fitted
        cells = fit.cells if fit is not None else np.zeros(0, np.int64)
        mean, var = self._arrivals.total(cells, now_s, self.horizon_s)
        if self.settings["total"].prize == "excess":
            var = self._arrivals.excess(cells, now_s + self.horizon_s)
        i, j = np.divmod(cells, self.grid.n_cols)
        nan = np.full(len(cells), np.nan)
        return (
            Matrix(self.grid, i, j, nan, var, static=True),
            Matrix(self.grid, i, j, nan.copy(), mean, static=True),
        )

    def _open_from_counts(self, now_s: float) -> tuple[Matrix, Matrix]:
        """``open`` forecast as ``ForecastRates(counts, model) > capacities/2``; the rate is
        the probability that this forecast is wrong now."""
        ctx = self.context(now_s)
        out = self.outputs()
        var, mean = self._forecast["open"].run(ctx, out.counts)
        half = self._half.run(ctx, out.capacities)
        # The program's own `open = counts > capacities/2`, with the forecast as `counts`.
        bound = {"counts": mean, "new": out.new, "capacities": out.capacities}
        open_hat = _matrix(self.program.run(ctx, bound, ("open",))["open"])
        thr = half.to_dense(fill=np.nan).reshape(-1)[mean.cell_id]
        sd = np.sqrt(np.maximum(var.value, 1e-12))
        p_open = ndtr((mean.value - thr) / sd)
        wrong = np.where(np.isfinite(thr), np.minimum(p_open, 1.0 - p_open), 0.0)
        rates = Matrix(mean.grid, mean.i, mean.j, np.full(len(mean), np.nan), wrong, static=True)
        return rates, open_hat

    def predicted(self, objective: str, now_s: float) -> FloatArray:
        """The forecast estimate of the objective on every cell at ``now_s`` (0 where unseen).

        Counts and totals are clipped at 0; ``open`` is the prediction thresholded at 1/2
        (a median, which is what minimises an absolute error).
        """
        _, pred = self.forecast(objective, now_s)
        out = pred.to_dense(fill=0.0).reshape(-1)
        if objective == "open":
            return (out > 0.5).astype(np.float64)
        clipped: FloatArray = np.maximum(out, 0.0)
        return clipped

    def rates(self, policy: str, now_s: float, objective: str = "counts") -> Matrix:
        """The policy's priority rates at ``now_s`` (ForecastRates watches ``objective``)."""
        ctx = self.context(now_s)
        if policy == "TTLRates":
            return self._ttl.run(ctx, self.outputs().counts)
        if policy == TTL_RETIRE:
            return self._keep(ctx)
        if policy == "ConstRates":
            return self._const.run(ctx)
        if policy != "ForecastRates":
            raise ParamError(f"rates policy must be one of {list(RATES)}, got {policy!r}")
        if objective in self._route:
            operand = self.outputs().operand(objective)
            forecast, _ = self._route[objective].run(ctx, operand)
        else:
            forecast, _ = self.forecast(objective, now_s)
        # rates = frates * TTLRates(counts, ttl): cells without parking are retired as TTL
        # retires them, instead of waiting for enough empty visits to fit a zero variance.
        keep = self._keep(ctx)
        rates = self._mul.run(ctx, forecast, keep)
        dense = np.full(self.grid.n_cells, np.nan)
        dense[rates.cell_id] = rates.value
        setting = self.settings[objective]
        if setting.rate_power != 1.0 or setting.prize != "rate":
            dense[rates.cell_id] = self._shape(
                rates.cell_id, rates.value, now_s, setting.rate_power, setting.prize
            )
        top = float(np.nanmax(dense)) if np.isfinite(dense).any() else 0.0
        top = top if top > 0 else 1.0
        ttl = keep.to_dense(fill=1.0).reshape(-1)
        if objective == "open":
            # No car seen yet: no capacity, so no `open` to forecast (open = count > 0/2 is
            # never true); explored like a cell never visited.
            cap = self.outputs().capacities.to_dense(fill=0.0).reshape(-1)
            dense[(cap <= 0) & (ttl > 0)] = np.nan
        dense[np.isnan(dense)] = top
        # A floor of RATE_FLOOR x the largest rate on cells TTL keeps: a zero variance fitted
        # from a few visits (a lot that has not changed yet) must not retire a cell for
        # ever, and drones must not idle while every variance is still zero.
        dense = np.maximum(dense, RATE_FLOOR * top * ttl)
        return Matrix.from_dense(self.grid, dense.reshape(self.grid.shape))

    def _keep(self, ctx: BatchContext) -> Matrix:
        """``TTLRates(counts, ttl)``, except that a retired cell whose observations (all
        empty) span less than ``retire_span_s`` keeps rate 1.

        A car park that is empty at night and happens to be seen twice in one night would
        otherwise be retired for ever (docs/scheduling.md, "Probes", 5).
        """
        counts = self.outputs().counts
        keep = self._ttl.run(ctx, counts)
        if self.retire_span_s <= 0 or len(counts) == 0:
            return keep
        n = self.grid.n_cells
        first = np.full(n, np.inf)
        last = np.full(n, -np.inf)
        np.minimum.at(first, counts.cell_id, counts.t)
        np.maximum.at(last, counts.cell_id, counts.t)
        dense = keep.to_dense(fill=1.0).reshape(-1)
        young = (dense == 0) & (last - first < self.retire_span_s)
        dense[young] = 1.0
        return Matrix.from_dense(self.grid, dense.reshape(self.grid.shape))

    def _shape(
        self, cells: IntArray, var: FloatArray, now_s: float, power: float, prize: str = "rate"
    ) -> FloatArray:
        """Error-optimal rates from ``ForecastRates``' variances (per hour, to a power).

        ``ForecastRates`` gives the variance ``horizon_s`` after now, which for a random
        walk is ``s^2 (tau + horizon_s)``, ``tau`` the time since the cell's latest
        delivered visit; ``Priority`` multiplies a rate by ``tau`` again. Used as it is, the
        prize grows like ``s^2 tau^2``, so a cell is visited at a rate proportional to
        ``s``. A random walk's mean absolute error over a revisit interval ``T`` is
        proportional to ``s sqrt(T)``; minimising the sum over cells for a fixed number of
        visits gives visit rates proportional to ``s^(2/3)`` (docs/scheduling.md, "Rate
        shaping"). So the rate is the variance per hour,
        ``var / (tau + horizon_s)``, to the power ``rate_power`` (1/3: ``s^(2/3)``).
        The objective's :class:`ForecastSetting` gives the power. With ``prize="level"``
        the rate is ``var ** power / (tau + horizon_s)`` instead, whose priority is about
        ``var ** power``.
        """
        last = self.visits.last_t[cells]
        tau = np.where(np.isfinite(last), np.maximum(now_s - last, 0.0), 0.0)
        span_h = (tau + self.horizon_s) / 3600.0
        if prize in ("level", "excess"):
            level: FloatArray = np.maximum(var, 0.0) ** power / span_h
            return level
        per_h = np.maximum(var, 0.0) / span_h
        out: FloatArray = per_h**power
        return out

    def priorities(self, policy: str, now_s: float, objective: str = "counts") -> FloatArray:
        """``Aggregate(rates, Priority)`` at ``now_s`` on every cell (0 where none)."""
        ctx = self.context(now_s)
        prio = self._priority.run(ctx, self.rates(policy, now_s, objective))
        return np.maximum(prio.to_dense(fill=0.0).reshape(-1), 0.0)


def _matrix(frame: object) -> Matrix:
    """``frame``, which the plan types as a matrix."""
    if not isinstance(frame, Matrix):  # pragma: no cover - the planner typed it
        raise ParamError(f"expected a matrix from the program, got {type(frame).__name__}")
    return frame


def running_total(new: Matrix) -> Matrix:
    """Each cell's ``Aggregate(new, Sum)`` as of each of its observations (time-varying)."""
    if len(new) == 0:
        return new
    cid = new.cell_id
    order = np.lexsort((new.t, cid))
    c, v = cid[order], new.value[order]
    csum = np.cumsum(v)
    first = np.ones(len(c), bool)
    first[1:] = c[1:] != c[:-1]
    starts = np.flatnonzero(first)
    base = np.repeat(csum[starts] - v[starts], np.diff(np.append(starts, len(c))))
    m = new[order]
    return Matrix(m.grid, m.i, m.j, m.t, csum - base, False)
