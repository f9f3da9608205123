"""Priority rate operators: ConstRates, TTLRates, ForecastRates (all give static matrices).

A rate says how fast a cell's priority grows; ``Aggregate(rates, Priority)`` adds rates up
over time since each cell was last observed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from skyquery.engine.context import BatchContext
from skyquery.engine.dataframes import Matrix
from skyquery.engine.forecast import FORECAST_MODELS, forecast_rates, model_class
from skyquery.engine.ops._common import grid_for
from skyquery.engine.registry import Operator, operator, param
from skyquery.errors import ParamError


@dataclass(frozen=True)
class ConstRatesParams:
    """The grid of the rates."""

    cell: Annotated[float | None, param("number", doc="cell side in metres (project default)")] = (
        None
    )

    def __post_init__(self) -> None:
        if self.cell is not None and not (np.isfinite(self.cell) and self.cell > 0):
            raise ParamError(f"cell must be a finite number of metres > 0, got {self.cell!r}")


@operator("ConstRates")
class ConstRates(Operator[ConstRatesParams]):
    """Rate 1 in every cell of the grid, so that drones visit all cells equally often.

    Example: ``priorities = Aggregate(ConstRates(), Priority)``.
    """

    inputs = ()
    output = Matrix
    params_type = ConstRatesParams
    static_output = True

    def run(self, ctx: BatchContext, *_: Any) -> Matrix:
        """Ones on the whole grid."""
        if self.params.cell is None:
            raise ParamError("ConstRates needs a cell size; the planner fills in the default")
        grid = grid_for(ctx, self.params.cell)
        return Matrix.from_dense(grid, np.ones(grid.shape))


@dataclass(frozen=True)
class TTLRatesParams:
    """How many empty observations retire a cell."""

    ttl: Annotated[int, param("int", doc="empty observations after which a cell's rate drops to 0")]

    def __post_init__(self) -> None:
        if isinstance(self.ttl, bool) or not isinstance(self.ttl, int) or self.ttl < 1:
            raise ParamError(f"ttl must be an integer >= 1, got {self.ttl!r}")


@operator("TTLRates")
class TTLRates(Operator[TTLRatesParams]):
    """Rate 1 everywhere until a cell has ``ttl`` observations of 0 and none above 0.

    A cell with any observation above 0 keeps rate 1 for ever; a cell with at least ``ttl``
    observations, all 0, gets rate 0; every other cell of the grid (fewer observations, or
    none) keeps rate 1.

    Example: ``rates = TTLRates(counts, 3)``.
    """

    inputs = (Matrix,)
    output = Matrix
    params_type = TTLRatesParams
    static_output = True

    def run(self, ctx: Any, m: Matrix) -> Matrix:
        """The rate of every cell of ``m``'s grid."""
        n = m.grid.n_cells
        zeros = np.bincount(m.cell_id[m.value == 0], minlength=n)
        positive = np.bincount(m.cell_id[m.value > 0], minlength=n) > 0
        rate = np.where((zeros >= self.params.ttl) & ~positive, 0.0, 1.0)
        return Matrix.from_dense(m.grid, rate.reshape(m.grid.shape))


@dataclass(frozen=True)
class ForecastRatesParams:
    """The forecasting model: one of :data:`~skyquery.engine.forecast.FORECAST_MODELS`."""

    model: Annotated[
        str, param("symbol", table=FORECAST_MODELS, doc="a forecasting model (table below)")
    ]
    horizon_s: Annotated[float, param("number", doc="the rate is the variance this far ahead")] = (
        3600.0
    )

    def __post_init__(self) -> None:
        if not (np.isfinite(self.horizon_s) and self.horizon_s > 0):
            raise ParamError(f"horizon_s must be a finite number > 0, got {self.horizon_s!r}")
        object.__setattr__(self, "model", FORECAST_MODELS.resolve(self.model, "model"))


@operator("ForecastRates")
class ForecastRates(Operator[ForecastRatesParams]):
    """Forecast each cell's value; the rate is the forecast's variance (rates, predictions).

    Each cell's observations form a sparse time series; the model is fitted to its
    differences ``o[k+1] - o[k]``. The first result, the priority rate, is the predictive
    variance of the cell's value ``horizon_s`` (default one hour) after the latest data; the
    second is the predicted value now (the predictive mean), in every observed cell.
    Both are static matrices that describe the latest time of the data.

    Code (not programs) may pass the model's own parameters, e.g.
    ``ForecastRates(ForecastRatesParams("SimpleGaussian"), SimpleGaussianParams(bins_per_day=6,
    pooling="shrink", tz="Europe/Berlin"))``; programs get the model's defaults.

    Example: ``rates, counts = ForecastRates(raw, SimpleGaussian)``.
    """

    inputs = (Matrix,)
    output = (Matrix, Matrix)
    params_type = ForecastRatesParams
    static_output = True

    def __init__(self, params: ForecastRatesParams, model_params: Any = None) -> None:
        super().__init__(params)
        #: The model's ``*Params`` (None: its defaults). Kept out of ``ForecastRatesParams``
        #: so that plans (and their golden text) show only what a program can set.
        self.model_params = model_params

    def run(self, ctx: BatchContext, m: Matrix) -> tuple[Matrix, Matrix]:
        """(rates, predictions) on ``m``'s grid."""
        if m.static:
            raise ParamError("ForecastRates expects a time-varying matrix, got a static one")
        cls = model_class(self.params.model)
        model = cls() if self.model_params is None else cls(self.model_params)  # type: ignore[call-arg]
        if len(m) == 0 or not np.isfinite(ctx.now_t):
            cid = np.zeros(0, np.int64)
            var = mean = np.zeros(0)
        else:
            model.fit(m.t, m.cell_id, m.value)
            cells = model.last.cell
            now = max(ctx.now_t, float(model.last.t_s.max()))
            _, mean = forecast_rates(model, cells, now)
            var, _ = forecast_rates(model, cells, now + self.params.horizon_s)
            ok = np.isfinite(var) & np.isfinite(mean)
            cid, var, mean = cells[ok], var[ok], mean[ok]
        i, j = np.divmod(cid, m.grid.n_cols)
        nan = np.full(len(cid), np.nan)
        return (
            Matrix(m.grid, i, j, nan, var, static=True),
            Matrix(m.grid, i, j, nan.copy(), mean, static=True),
        )
