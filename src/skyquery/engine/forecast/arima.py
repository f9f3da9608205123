"""``ARIMA``: per-cell ARIMA(p, 1, q) with statsforecast.

ARIMA with one difference on a cell's observed values *is* an ARMA(p, q) on its
differences, which is what the paper fits. The series is taken in observation order, one
step per observation; the step length of a cell is its median time between observations.
A prediction ``h = ceil((t - t0) / step)`` steps ahead has the forecast's variance
(``se^2`` from statsforecast's ``predict_arima``), which grows with ``h``; its mean is the
last value plus the forecast's change. Cells with fewer than ``min_samples`` observations
use a random walk with the pooled per-step variance of all cells' differences. Each cell
keeps at most ``max_points`` latest values. The fit is deterministic, so
:meth:`ARIMA.from_state` refits from the stored series.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from skyquery.engine.forecast.base import (
    Differences,
    FloatArray,
    ForecastModel,
    LastObs,
    broadcast_query,
)
from skyquery.errors import ParamError


@dataclass(frozen=True)
class ARIMAParams:
    """Parameters of :class:`ARIMA`.

    Parameters
    ----------
    p, q : int
        Autoregressive and moving-average orders on the differences.
    max_points : int
        Latest observations kept per cell.
    min_samples : int
        Observations a cell needs for its own model (at least ``p + q + 3``).
    prior_var_per_step : float
        Per-step variance when no cell has data.
    """

    p: int = 1
    q: int = 1
    max_points: int = 500
    min_samples: int = 10
    prior_var_per_step: float = 1.0

    def __post_init__(self) -> None:
        for name, least in (("p", 0), ("q", 0), ("max_points", 4), ("min_samples", 4)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < least:
                raise ParamError(f"{name} must be an integer >= {least}, got {v!r}")
        if self.min_samples < self.p + self.q + 3:
            raise ParamError(
                f"min_samples must be at least p + q + 3 = {self.p + self.q + 3}, "
                f"got {self.min_samples}"
            )
        if not (np.isfinite(self.prior_var_per_step) and self.prior_var_per_step >= 0):
            raise ParamError(f"prior_var_per_step must be >= 0, got {self.prior_var_per_step!r}")


class ARIMA(ForecastModel):
    """Per-cell ARIMA(p, 1, q) (statsforecast) on the observed series.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> t = np.arange(0, 60 * 900, 900.0)
    >>> m = ARIMA().fit(t, np.zeros(60, int), np.cumsum(rng.normal(size=60)))
    >>> _, var = m.predict([0, 0], t[-1] + [900, 9000], t[-1], 0.0)
    >>> bool(var[1] > var[0])
    True
    """

    name = "ARIMA"

    def __init__(self, params: ARIMAParams | None = None) -> None:
        super().__init__()
        self.params = params or ARIMAParams()
        self._reset()

    def _reset(self) -> None:
        self.series: dict[int, FloatArray] = {}  # cell -> (k, 2) rows of t_s, value
        self.models: dict[int, Any] = {}

    def _absorb(self, diffs: Differences) -> None:
        cells, start = np.unique(diffs.cell, return_index=True)
        parts = np.split(np.column_stack([diffs.t0_s, diffs.t1_s, diffs.d]), start[1:])
        for c, part in zip(cells.tolist(), parts, strict=True):
            old = self.series.get(c)
            if old is None:
                # The first value is unknown in absolute terms only up to a constant, which
                # ARIMA(p, 1, q) ignores; start the series at 0.
                old = np.array([[part[0, 0], 0.0]])
            level = old[-1, 1] + np.cumsum(part[:, 2])
            self.series[c] = np.concatenate([old, np.column_stack([part[:, 1], level])])[
                -self.params.max_points :
            ]
            self._fit_cell(c)

    def _fit_cell(self, c: int) -> None:
        from statsforecast.models import ARIMA as SFARIMA

        s = self.series[c]
        if len(s) < self.params.min_samples:
            return
        y = s[:, 1]
        if np.ptp(np.diff(y)) == 0.0:
            self.models[c] = ("constant", float(np.diff(y)[0]))
            return
        self.models[c] = SFARIMA(order=(self.params.p, 1, self.params.q)).fit(y)

    def _step_s(self, c: int) -> float:
        t = self.series[c][:, 0]
        return float(np.median(np.diff(t))) if len(t) > 1 else 1.0

    def _pooled(self) -> tuple[float, float]:
        """Pooled per-step variance of differences, and median step, over all cells."""
        if not self.series:
            return self.params.prior_var_per_step, 3600.0
        d = np.concatenate([np.diff(s[:, 1]) for s in self.series.values()])
        dt = np.concatenate([np.diff(s[:, 0]) for s in self.series.values()])
        if len(d) < 2:
            return self.params.prior_var_per_step, float(dt[0]) if len(dt) else 3600.0
        return float(np.var(d, ddof=1)), float(np.median(dt))

    def predict(
        self,
        cell_ids: ArrayLike,
        t_s: ArrayLike,
        last_obs_t_s: ArrayLike,
        last_value: ArrayLike,
    ) -> tuple[FloatArray, FloatArray]:
        """Predictive ``(mean, variance)`` at ``t_s`` from the last observation."""
        from statsforecast.arima import predict_arima

        c, t, t0, v = broadcast_query(cell_ids, t_s, last_obs_t_s, last_value)
        pooled_var, pooled_step = self._pooled()
        mean = v.copy()
        var = pooled_var * np.maximum(1.0, np.ceil((t - t0) / pooled_step))
        for cell in np.unique(c).tolist():
            model = self.models.get(cell)
            if model is None:
                continue
            sel = c == cell
            h = np.maximum(1, np.ceil((t[sel] - t0[sel]) / self._step_s(cell))).astype(int)
            if isinstance(model, tuple):
                mean[sel] = v[sel] + model[1] * h
                var[sel] = 0.0
                continue
            fm, se = predict_arima(model.model_, n_ahead=int(h.max()), se_fit=True)
            last = self.series[cell][-1, 1]
            mean[sel] = v[sel] + (np.asarray(fm)[h - 1] - last)
            var[sel] = np.asarray(se)[h - 1] ** 2
        return mean, var

    def state_dict(self) -> dict[str, Any]:
        """Parameters, each cell's kept series and the last observations."""
        return {
            "model": self.name,
            "params": asdict(self.params),
            "series": {str(c): s.tolist() for c, s in self.series.items()},
            "last": self.last.to_state(),
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> ARIMA:
        """Rebuild from :meth:`state_dict`, refitting each cell (deterministic)."""
        m = cls(ARIMAParams(**state["params"]))
        for key, rows in state["series"].items():
            c = int(key)
            m.series[c] = np.asarray(rows, dtype=np.float64).reshape(-1, 2)
            m._fit_cell(c)
        m.last = LastObs.from_state(state["last"])
        return m
