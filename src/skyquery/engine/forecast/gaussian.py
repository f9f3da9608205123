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

Pooling. ``pooling="fallback"`` (the default): a (cell, bin) with fewer than
``min_samples`` differences borrows, in turn, from the cell over all bins, the bin over all
cells, all cells and bins, and finally the prior ``prior_var_per_s`` with zero drift.

``pooling="shrink"``: empirical-Bayes shrinkage instead of a hard switch. With ``k =
prior_n`` pseudo-differences and ``w = n - 1`` the degrees of freedom of a moment variance
(``w = 0`` where it is undefined), each level is a count-weighted average of its own
estimate and the level above::

    V_all       = var_all                                    (or prior_var_per_s: no data)
    V_cell[c]   = (w_c  var_c  + k V_all) / (w_c  + k)       the cell over all bins
    V_bin[b]    = (w_b  var_b  + k V_all) / (w_b  + k)       the bin over all cells
    P[c, b]     = V_cell[c] * V_bin[b] / V_all               cell level x bin shape
    V[c, b]     = (w_cb var_cb + k P[c, b]) / (w_cb + k)

and the drift likewise, with ``n`` as the weight, but toward no drift at the cell level:
``D_cell = n_c d_c / (n_c + k)``, ``D[c, b] = (n_cb d_cb + k D_cell) / (n_cb + k)``. (A
city-wide drift is a sum of cells of every size; lent to a small or empty cell it predicts
cars that are not there.) A (cell, bin) with many differences stands on its own; one with
none gets its cell's level shaped by the city's time-of-day profile of variance.

Local time. Bins are local time of day: a fixed ``utc_offset_s``, or the offsets of a time
zone ``tz`` (``"Europe/Berlin"``: daylight saving time included; each difference is binned
by the offset at its midpoint, and a prediction interval uses the offset at its start).
``weekend=True`` keeps separate bins for Saturdays and Sundays (local days).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from typing import Any
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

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
from skyquery.units import DAY_S

_N_STATS = 6  # n, sum dt, sum dt^2, sum d, sum d^2, sum d*dt
#: How a sparse (cell, bin) borrows strength (see the module docstring).
POOLING: tuple[str, ...] = ("fallback", "shrink")


@dataclass(frozen=True)
class SimpleGaussianParams:
    """Parameters of :class:`SimpleGaussian`.

    Parameters
    ----------
    bins_per_day : int
        Time-of-day bins (24: hours; 6: four-hour bins). Must divide a day into whole
        seconds.
    utc_offset_s : float
        Local time minus UTC, seconds; bins are in local time. Ignored when ``tz`` is set.
    min_samples : int
        ``pooling="fallback"``: differences a (cell, bin) needs before it stands on its own.
    prior_var_per_s : float
        Variance per second used when there is no data at all.
    pooling : {"fallback", "shrink"}
        Hard fallback to the next level, or empirical-Bayes shrinkage toward it.
    prior_n : float
        ``pooling="shrink"``: the pseudo-count ``k`` of each level's prior (> 0).
    tz : str or None
        An IANA time zone (``"Europe/Berlin"``) whose local time the bins follow.
    weekend : bool
        Separate bins for Saturdays and Sundays (local).
    """

    bins_per_day: int = 24
    utc_offset_s: float = 0.0
    min_samples: int = 5
    prior_var_per_s: float = 1.0 / 3600.0
    pooling: str = "fallback"
    prior_n: float = 5.0
    tz: str | None = None
    weekend: bool = False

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
        if self.pooling not in POOLING:
            raise ParamError(f"pooling must be one of {list(POOLING)}, got {self.pooling!r}")
        k = self.prior_n
        if isinstance(k, bool) or not (isinstance(k, int | float) and np.isfinite(k) and k > 0):
            raise ParamError(f"prior_n must be a finite number > 0, got {k!r}")
        if self.tz is not None:
            try:
                ZoneInfo(self.tz)
            except (ZoneInfoNotFoundError, ValueError):
                raise ParamError(
                    f"tz must be an IANA time zone like 'Europe/Berlin', got {self.tz!r}"
                ) from None
        if not isinstance(self.weekend, bool):
            raise ParamError(f"weekend must be True or False, got {self.weekend!r}")

    @property
    def n_bins(self) -> int:
        """Bins in all: ``bins_per_day``, twice that with ``weekend``."""
        return self.bins_per_day * (2 if self.weekend else 1)

    def offsets_s(self, t_s: FloatArray) -> FloatArray:
        """Local time minus UTC at each time, seconds (``tz``'s, else ``utc_offset_s``)."""
        t = np.asarray(t_s, dtype=np.float64)
        if self.tz is None:
            return np.full(t.shape, float(self.utc_offset_s))
        zone = ZoneInfo(self.tz)
        # Offsets change on whole hours: look up each distinct UTC hour once, not each row.
        hours, inverse = np.unique(np.floor(t / 3600.0), return_inverse=True)
        off = np.array(
            [
                datetime.fromtimestamp(h * 3600.0, UTC).astimezone(zone).utcoffset().total_seconds()  # type: ignore[union-attr]
                for h in hours
            ],
            dtype=np.float64,
        )
        out: FloatArray = off[inverse].reshape(t.shape)
        return out


def _weekend_days_before(day: FloatArray) -> FloatArray:
    """Saturdays and Sundays among the days ``0 .. day-1`` since 1970-01-01 (a Thursday)."""
    weeks = np.floor(day / 7.0)
    rest = day - 7.0 * weeks  # 0..6; days 2 and 3 of each block are Saturday, Sunday
    out: FloatArray = 2.0 * weeks + np.clip(rest - 2.0, 0.0, 2.0)
    return out


def time_in_bins(
    t0_s: FloatArray,
    t1_s: FloatArray,
    bins: int,
    offset_s: float | FloatArray,
    weekend: bool = False,
) -> FloatArray:
    """Seconds of each interval ``[t0, t1]`` spent in each bin: ``(q, bins)``.

    With ``weekend`` the result has ``2 * bins`` columns: weekday bins, then weekend bins.
    ``offset_s`` (local minus UTC) may be one number or one per interval.
    """
    width = DAY_S / bins
    edges = np.arange(bins) * width
    off = np.broadcast_to(np.asarray(offset_s, dtype=np.float64), np.shape(t0_s))

    def cum(t: FloatArray) -> FloatArray:
        tl = t + off
        days = np.floor(tl / DAY_S)
        part = np.clip((tl - days * DAY_S)[:, None] - edges, 0.0, width)
        if not weekend:
            whole: FloatArray = days[:, None] * width + part
            return whole
        we_days = _weekend_days_before(days)
        today_we = (_weekend_days_before(days + 1.0) - we_days) > 0
        wd = (days - we_days)[:, None] * width + np.where(today_we[:, None], 0.0, part)
        we = we_days[:, None] * width + np.where(today_we[:, None], part, 0.0)
        both: FloatArray = np.concatenate([wd, we], axis=1)
        return both

    out: FloatArray = cum(t1_s) - cum(t0_s)
    return out


def bin_of(t_s: FloatArray, params: SimpleGaussianParams) -> IntArray:
    """The bin of each time (local time of day; weekend bins after the weekday ones)."""
    tl = np.asarray(t_s, dtype=np.float64) + params.offsets_s(t_s)
    b = (np.mod(tl, DAY_S) // (DAY_S / params.bins_per_day)).astype(np.int64)
    b = np.minimum(b, params.bins_per_day - 1)
    if params.weekend:
        day = np.floor(tl / DAY_S)
        we = (_weekend_days_before(day + 1.0) - _weekend_days_before(day)) > 0
        b = b + params.bins_per_day * we.astype(np.int64)
    return b


def _estimate(stats: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(n, drift_per_s, var_per_s)`` from stacked six-sums ``(..., 6)``."""
    n, sdt, sdt2, sd, sd2, sddt = np.moveaxis(stats, -1, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        drift = np.where(sdt > 0, sd / sdt, 0.0)
        rss = np.maximum(sd2 - 2.0 * drift * sddt + drift**2 * sdt2, 0.0)
        denom = sdt - np.where(sdt > 0, sdt2 / sdt, 0.0)
        var = np.where(denom > 0, rss / denom, np.nan)
    return n, drift, var


def _shrink(n: FloatArray, own: FloatArray, prior: FloatArray, k: float) -> FloatArray:
    """``(n * own + k * prior) / (n + k)``, with ``n = 0`` where ``own`` is undefined."""
    w = np.where(np.isfinite(own), np.maximum(n, 0.0), 0.0)
    out: FloatArray = (w * np.nan_to_num(own) + k * prior) / (w + k)
    return out


def shrunk_params(
    stats: FloatArray, all_stats: FloatArray, prior_var_per_s: float, k: float
) -> tuple[FloatArray, FloatArray]:
    """Empirical-Bayes ``(drift, var)`` per (cell, bin) from six-sums (module docstring).

    Parameters
    ----------
    stats : (q, bins, 6)
        The queried cells' sums (zeros for an unknown cell).
    all_stats : (cells, bins, 6)
        Every cell's sums (the city-wide levels).
    prior_var_per_s : float
        The variance when there is no data at all.
    k : float
        Pseudo-count of each prior.

    Examples
    --------
    With no data anywhere, every (cell, bin) gets the prior:

    >>> drift, var = shrunk_params(np.zeros((1, 2, 6)), np.zeros((1, 2, 6)), 0.5, 5.0)
    >>> drift.tolist(), var.tolist()
    ([[0.0, 0.0]], [[0.5, 0.5]])
    """
    n_a, _, v_a = _estimate(all_stats.sum((0, 1)))
    v_all = float(v_a) if np.isfinite(v_a) and n_a > 1 else float(prior_var_per_s)
    n_b, _, v_b = _estimate(all_stats.sum(0))  # (bins,)
    n_c, d_c, v_c = _estimate(stats.sum(1))  # (q,)
    n_cb, d_cb, v_cb = _estimate(stats)  # (q, bins)
    vb = _shrink(n_b - 1.0, v_b, np.full(v_b.shape, v_all), k)
    vc = _shrink(n_c - 1.0, v_c, np.full(v_c.shape, v_all), k)
    shape = vb / v_all if v_all > 0 else np.ones_like(vb)
    prior = vc[:, None] * shape[None, :]
    var = _shrink(n_cb - 1.0, v_cb, prior, k)
    dc = _shrink(n_c, d_c, np.zeros(d_c.shape), k)
    drift = _shrink(n_cb, d_cb, np.broadcast_to(dc[:, None], d_cb.shape), k)
    return drift, var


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
        self.stats: FloatArray = np.zeros((0, self.params.n_bins, _N_STATS))

    def _absorb(self, diffs: Differences) -> None:
        if not len(diffs):
            return
        p = self.params
        nb = p.n_bins
        cells = np.union1d(self.cells, diffs.cell)
        if len(cells) != len(self.cells):
            grown = np.zeros((len(cells), nb, _N_STATS))
            grown[np.searchsorted(cells, self.cells)] = self.stats
            self.cells, self.stats = cells, grown
        b = bin_of((diffs.t0_s + diffs.t1_s) / 2.0, p)
        ci = np.searchsorted(self.cells, diffs.cell)
        dt = diffs.t1_s - diffs.t0_s
        d = diffs.d
        flat = ci * nb + b
        size = len(self.cells) * nb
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
        nb = p.n_bins
        drift = np.zeros((len(c), nb))
        var = np.full((len(c), nb), p.prior_var_per_s)
        if not len(self.cells):
            return drift, var
        i = np.minimum(np.searchsorted(self.cells, c), len(self.cells) - 1)
        known = self.cells[i] == c
        cell_stats = np.where(known[:, None, None], self.stats[i], 0.0)
        if p.pooling == "shrink":
            return shrunk_params(cell_stats, self.stats, p.prior_var_per_s, float(p.prior_n))
        filled = np.zeros((len(c), nb), bool)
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
        p = self.params
        drift, var = self.bin_params(c)
        tau = time_in_bins(t0, t, p.bins_per_day, p.offsets_s(t0), p.weekend)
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
            len(m.cells), m.params.n_bins, _N_STATS
        )
        m.last = LastObs.from_state(state["last"])
        return m
