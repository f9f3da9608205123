"""``SimpleGaussian``: a per-cell, per-time-of-day Gaussian of the differences.

Model. A cell's value moves like a random walk whose drift and variance depend on the
time of day: over a short interval of length ``dt`` in time-of-day bin ``b``, the change is
``N(drift[b] * dt, var[b] * dt)`` (``drift`` in value units per second, ``var`` in squared
value units per second). Over a longer interval the bins add up: the prediction from the
last observation at ``t0`` to ``t`` is ``N(last + sum_b drift[b] tau_b, sum_b var[b] tau_b)``,
``tau_b`` being the seconds of ``[t0, t]`` that fall in bin ``b``. So the variance grows
with the time since the last observation, and faster through a busy hour.

Fit. Each difference goes to the bin of its interval's midpoint (local time,
``utc_offset_s``). Per (cell, bin) the model keeps six sums, ``n``, ``sum dt``, ``sum dt^2``,
``sum d``, ``sum d^2`` and ``sum d dt``, from which ``drift = sum d / sum dt`` and the
unbiased moment estimate ``var = RSS / (sum dt - sum dt^2 / sum dt)``. Sums add, so fitting
all rows at once and adding them flight by flight give the same sums (bit for bit when
values and times are whole numbers, as counts and seconds are).

Pooling. A (cell, bin) with fewer than ``min_samples`` differences borrows, in turn, from
the cell over all bins, the bin over all cells, all cells and bins, and finally the prior
``prior_var_per_s`` with zero drift.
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
    IntArray,
    LastObs,
    broadcast_query,
)
from skyquery.errors import ParamError

DAY_S = 86400.0
_N_STATS = 6  # n, sum dt, sum dt^2, sum d, sum d^2, sum d*dt


@dataclass(frozen=True)
class SimpleGaussianParams:
    """Parameters of :class:`SimpleGaussian`.

    Parameters
    ----------
    bins_per_day : int
        Time-of-day bins (24: hours). Must divide a day into whole seconds.
    utc_offset_s : float
        Local time minus UTC, seconds; bins are in local time.
    min_samples : int
        Differences a (cell, bin) needs before it stands on its own.
    prior_var_per_s : float
        Variance per second used when there is no data at all.
    """

    bins_per_day: int = 24
    utc_offset_s: float = 0.0
    min_samples: int = 5
    prior_var_per_s: float = 1.0 / 3600.0

    def __post_init__(self) -> None:
        b = self.bins_per_day
        if isinstance(b, bool) or not isinstance(b, int) or b < 1 or 86400 % b:
            raise ParamError(f"bins_per_day must be a whole divisor of 86400, got {b!r}")
        if not np.isfinite(self.utc_offset_s) or abs(self.utc_offset_s) > DAY_S:
            raise ParamError(f"utc_offset_s must be within one day, got {self.utc_offset_s!r}")
        m = self.min_samples
        if isinstance(m, bool) or not isinstance(m, int) or m < 2:
            raise ParamError(f"min_samples must be an integer >= 2, got {m!r}")
        if not (np.isfinite(self.prior_var_per_s) and self.prior_var_per_s >= 0):
            raise ParamError(f"prior_var_per_s must be >= 0, got {self.prior_var_per_s!r}")


def time_in_bins(t0_s: FloatArray, t1_s: FloatArray, bins: int, offset_s: float) -> FloatArray:
    """Seconds of each interval ``[t0, t1]`` spent in each time-of-day bin: ``(q, bins)``."""
    width = DAY_S / bins
    edges = np.arange(bins) * width

    def cum(t: FloatArray) -> FloatArray:
        tl = t + offset_s
        days = np.floor(tl / DAY_S)
        tod = tl - days * DAY_S
        return days[:, None] * width + np.clip(tod[:, None] - edges, 0.0, width)

    out: FloatArray = cum(t1_s) - cum(t0_s)
    return out


def _estimate(stats: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(n, drift_per_s, var_per_s)`` from stacked six-sums ``(..., 6)``."""
    n, sdt, sdt2, sd, sd2, sddt = np.moveaxis(stats, -1, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        drift = np.where(sdt > 0, sd / sdt, 0.0)
        rss = np.maximum(sd2 - 2.0 * drift * sddt + drift**2 * sdt2, 0.0)
        denom = sdt - np.where(sdt > 0, sdt2 / sdt, 0.0)
        var = np.where(denom > 0, rss / denom, np.nan)
    return n, drift, var


class SimpleGaussian(ForecastModel):
    """Per-cell, per-time-of-day Gaussian random walk, fitted on differences.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 20 * 900, 900.0)
    >>> m = SimpleGaussian().fit(t, np.zeros(20, int), np.arange(20.0))
    >>> mean, var = m.predict([0], [t[-1] + 900], [t[-1]], [19.0])
    >>> float(mean[0]), float(var[0])
    (20.0, 0.0)
    """

    name = "SimpleGaussian"

    def __init__(self, params: SimpleGaussianParams | None = None) -> None:
        super().__init__()
        self.params = params or SimpleGaussianParams()
        self._reset()

    def _reset(self) -> None:
        self.cells: IntArray = np.empty(0, np.int64)
        self.stats: FloatArray = np.zeros((0, self.params.bins_per_day, _N_STATS))

    def _absorb(self, diffs: Differences) -> None:
        if not len(diffs):
            return
        p = self.params
        cells = np.union1d(self.cells, diffs.cell)
        if len(cells) != len(self.cells):
            grown = np.zeros((len(cells), p.bins_per_day, _N_STATS))
            grown[np.searchsorted(cells, self.cells)] = self.stats
            self.cells, self.stats = cells, grown
        mid = (diffs.t0_s + diffs.t1_s) / 2.0 + p.utc_offset_s
        b = (np.mod(mid, DAY_S) // (DAY_S / p.bins_per_day)).astype(np.int64)
        b = np.minimum(b, p.bins_per_day - 1)
        ci = np.searchsorted(self.cells, diffs.cell)
        dt = diffs.t1_s - diffs.t0_s
        d = diffs.d
        flat = ci * p.bins_per_day + b
        size = len(self.cells) * p.bins_per_day
        add = np.stack(
            [
                np.bincount(flat, minlength=size).astype(np.float64),
                np.bincount(flat, dt, size),
                np.bincount(flat, dt * dt, size),
                np.bincount(flat, d, size),
                np.bincount(flat, d * d, size),
                np.bincount(flat, d * dt, size),
            ],
            axis=-1,
        )
        self.stats = self.stats + add.reshape(self.stats.shape)

    def bin_params(self, cell_ids: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Per-bin ``(drift_per_s, var_per_s)`` of each cell, ``(q, bins)``, after pooling."""
        p = self.params
        c = np.asarray(cell_ids, dtype=np.int64).reshape(-1)
        nb = p.bins_per_day
        drift = np.zeros((len(c), nb))
        var = np.full((len(c), nb), p.prior_var_per_s)
        if not len(self.cells):
            return drift, var
        filled = np.zeros((len(c), nb), bool)
        i = np.minimum(np.searchsorted(self.cells, c), len(self.cells) - 1)
        known = self.cells[i] == c
        cell_stats = np.where(known[:, None, None], self.stats[i], 0.0)
        levels = [
            cell_stats,  # this cell, this bin
            np.broadcast_to(cell_stats.sum(1, keepdims=True), cell_stats.shape),  # cell
            np.broadcast_to(self.stats.sum(0)[None], cell_stats.shape),  # this bin, all cells
            np.broadcast_to(self.stats.sum((0, 1))[None, None], cell_stats.shape),  # all
        ]
        for lvl in levels:
            n, dr, vr = _estimate(lvl)
            use = ~filled & (n >= p.min_samples) & np.isfinite(vr)
            drift[use], var[use] = dr[use], vr[use]
            filled |= use
        return drift, var

    def predict(
        self,
        cell_ids: ArrayLike,
        t_s: ArrayLike,
        last_obs_t_s: ArrayLike,
        last_value: ArrayLike,
    ) -> tuple[FloatArray, FloatArray]:
        """Predictive ``(mean, variance)`` at ``t_s`` from the last observation."""
        c, t, t0, v = broadcast_query(cell_ids, t_s, last_obs_t_s, last_value)
        drift, var = self.bin_params(c)
        tau = time_in_bins(t0, t, self.params.bins_per_day, self.params.utc_offset_s)
        return v + (drift * tau).sum(1), (var * tau).sum(1)

    def state_dict(self) -> dict[str, Any]:
        """Parameters, per-(cell, bin) sums and last observations, as lists."""
        return {
            "model": self.name,
            "params": asdict(self.params),
            "cells": self.cells.tolist(),
            "stats": self.stats.tolist(),
            "last": self.last.to_state(),
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> SimpleGaussian:
        """Rebuild from :meth:`state_dict`."""
        m = cls(SimpleGaussianParams(**state["params"]))
        m.cells = np.asarray(state["cells"], dtype=np.int64)
        m.stats = np.asarray(state["stats"], dtype=np.float64).reshape(
            len(m.cells), m.params.bins_per_day, _N_STATS
        )
        m.last = LastObs.from_state(state["last"])
        return m
