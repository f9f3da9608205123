"""``GP``: a Gaussian process (scikit-learn) on each cell's rate of change.

Each difference ``d`` over ``[t0, t1]`` gives an average rate ``d / dt`` at the interval's
midpoint. Per cell, a GP with a daily periodic kernel (``C * ExpSineSquared``, period one
day) regresses those rates on time, each with the known noise of an average over ``dt`` of a
random walk, ``sigma_w^2 / dt`` (``sigma_w^2`` per second, the cell's residual diffusion).
The prediction from ``t0`` to ``t`` (``h = t - t0``) at the midpoint's rate ``N(m, s^2)`` is
``N(last + m h, s^2 h^2 + sigma_w^2 h)``: its variance grows with the time since the last
observation. Cells with fewer than ``min_samples`` differences use the pooled diffusion of
all cells and zero drift. Each cell keeps at most ``max_points`` latest differences.

The fitted kernel parameters are stored, so :meth:`GP.from_state` rebuilds the same model
without running the optimiser again.
"""

from __future__ import annotations

import warnings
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
from skyquery.units import DAY_S


@dataclass(frozen=True)
class GPParams:
    """Parameters of :class:`GP`.

    Parameters
    ----------
    max_points : int
        Latest differences kept per cell (a GP fit costs the cube of this).
    min_samples : int
        Differences a cell needs for its own GP.
    prior_var_per_s : float
        Diffusion variance per second when no cell has data.
    """

    max_points: int = 300
    min_samples: int = 5
    prior_var_per_s: float = 1.0 / 3600.0

    def __post_init__(self) -> None:
        for name, least in (("max_points", 2), ("min_samples", 2)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < least:
                raise ParamError(f"{name} must be an integer >= {least}, got {v!r}")
        if not (np.isfinite(self.prior_var_per_s) and self.prior_var_per_s >= 0):
            raise ParamError(f"prior_var_per_s must be >= 0, got {self.prior_var_per_s!r}")


def _diffusion(d: FloatArray, dt: FloatArray, rate: float) -> float:
    return float(((d - rate * dt) ** 2).sum() / dt.sum())


class _CellGP:
    """One cell's fitted GP on rates (in units per second, inputs in days)."""

    def __init__(self, mid_s: FloatArray, dt: FloatArray, d: FloatArray, theta: Any) -> None:
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import ConstantKernel, ExpSineSquared

        self.rate0 = float(d.sum() / dt.sum())
        self.sigma_w2 = _diffusion(d, dt, self.rate0)
        r = d / dt
        self.scale = float(np.std(r)) or 1.0
        self.gp = None
        self.theta = theta
        if self.sigma_w2 <= 0.0:
            return  # a deterministic cell: constant rate, no variance
        kernel = ConstantKernel(1.0, (1e-4, 1e4)) * ExpSineSquared(
            1.0, 1.0, length_scale_bounds=(1e-2, 1e2), periodicity_bounds="fixed"
        )
        alpha = self.sigma_w2 / dt / self.scale**2
        if theta is not None:
            kernel = kernel.clone_with_theta(np.asarray(theta, dtype=np.float64))
        gp = GaussianProcessRegressor(
            kernel, alpha=alpha, optimizer=None if theta is not None else "fmin_l_bfgs_b"
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gp.fit((mid_s / DAY_S)[:, None], (r - self.rate0) / self.scale)
        self.gp = gp
        self.theta = gp.kernel_.theta.tolist()

    def rate(self, mid_s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Mean and variance of the rate at ``mid_s``."""
        if self.gp is None:
            return np.full(len(mid_s), self.rate0), np.zeros(len(mid_s))
        m, s = self.gp.predict((mid_s / DAY_S)[:, None], return_std=True)
        return self.rate0 + m * self.scale, (s * self.scale) ** 2


class GP(ForecastModel):
    """A per-cell Gaussian process on the rate of change (scikit-learn).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> t = np.arange(0, 40 * 900, 900.0)
    >>> m = GP().fit(t, np.zeros(40, int), np.cumsum(rng.normal(size=40)))
    >>> _, var = m.predict([0, 0], t[-1] + [900, 7200], t[-1], 0.0)
    >>> bool(var[1] > var[0])
    True
    """

    name = "GP"

    def __init__(self, params: GPParams | None = None) -> None:
        super().__init__()
        self.params = params or GPParams()
        self._reset()

    def _reset(self) -> None:
        self.data: dict[int, FloatArray] = {}  # cell -> (k, 3) rows of mid_s, dt, d
        self.models: dict[int, _CellGP] = {}

    def _absorb(self, diffs: Differences) -> None:
        rows = np.column_stack([(diffs.t0_s + diffs.t1_s) / 2.0, diffs.t1_s - diffs.t0_s, diffs.d])
        cells, start = np.unique(diffs.cell, return_index=True)
        for c, part in zip(cells.tolist(), np.split(rows, start[1:]), strict=True):
            old = self.data.get(c, np.empty((0, 3)))
            self.data[c] = np.concatenate([old, part])[-self.params.max_points :]
            self._fit_cell(c, None)

    def _fit_cell(self, c: int, theta: Any) -> None:
        rows = self.data[c]
        if len(rows) >= self.params.min_samples:
            self.models[c] = _CellGP(rows[:, 0], rows[:, 1], rows[:, 2], theta)

    def _pooled_var_per_s(self) -> float:
        if not self.data:
            return self.params.prior_var_per_s
        rows = np.concatenate(list(self.data.values()))
        return _diffusion(rows[:, 2], rows[:, 1], 0.0)

    def predict(
        self,
        cell_ids: ArrayLike,
        t_s: ArrayLike,
        last_obs_t_s: ArrayLike,
        last_value: ArrayLike,
    ) -> tuple[FloatArray, FloatArray]:
        """Predictive ``(mean, variance)`` at ``t_s`` from the last observation."""
        c, t, t0, v = broadcast_query(cell_ids, t_s, last_obs_t_s, last_value)
        h = t - t0
        mid = (t + t0) / 2.0
        mean = v.copy()
        var = self._pooled_var_per_s() * h
        for cell in np.unique(c).tolist():
            model = self.models.get(cell)
            if model is None:
                continue
            sel = c == cell
            m, s2 = model.rate(mid[sel])
            mean[sel] = v[sel] + m * h[sel]
            var[sel] = s2 * h[sel] ** 2 + model.sigma_w2 * h[sel]
        return mean, var

    def state_dict(self) -> dict[str, Any]:
        """Parameters, each cell's kept differences and fitted kernel, last observations."""
        return {
            "model": self.name,
            "params": asdict(self.params),
            "cells": {
                str(c): {
                    "rows": rows.tolist(),
                    "theta": self.models[c].theta if c in self.models else None,
                }
                for c, rows in self.data.items()
            },
            "last": self.last.to_state(),
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> GP:
        """Rebuild from :meth:`state_dict` (no optimiser run: the kernel is stored)."""
        m = cls(GPParams(**state["params"]))
        for key, cell in state["cells"].items():
            c = int(key)
            m.data[c] = np.asarray(cell["rows"], dtype=np.float64).reshape(-1, 3)
            m._fit_cell(c, cell["theta"])
        m.last = LastObs.from_state(state["last"])
        return m
