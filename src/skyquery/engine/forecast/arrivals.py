"""How many cars came: arrivals estimated from sparse visits whose counts are censored.

A drone that visits a cell sees the cars parked there (``count``) and which of them it has
not seen before (``new``). Between two visits of a cell, ``A`` cars arrived; the visit sees
``new = min(A, count)`` of them (the cars that left first are the ones that came first). So a
gap with ``new < count`` measures its arrivals exactly, and a gap with ``new == count``
(every parked car is new: the lot turned over) says only that ``A >= count``. Summing
``new`` (the program's ``total = Aggregate(new, Sum)``) therefore under-counts every
turned-over gap, and counts nothing since the latest visit.

Model. Arrivals in cell ``c`` are Poisson with a rate ``lambda_c(b)`` per second in each of
``bins_per_day`` bins of local time of day (twice as many with ``weekend``: weekday bins,
then weekend bins). The rates are fitted by EM on every gap:

* E-step: a censored gap's arrivals are imputed as ``E[A | A >= count]`` under
  ``Poisson(Lambda)``, ``Lambda = sum_b lambda_c(b) exposure(b)``; that is
  ``Lambda P(A >= count - 1) / P(A >= count)``; an exact gap keeps ``new``. Each gap's
  arrivals are split between the bins it spans in proportion to ``lambda_c(b) exposure(b)``.
* M-step, with two levels of shrinkage: the city's rate per space ``s(b)`` (the arrivals of
  all cells over their exposure times their size, the largest count seen); each cell's
  scale ``a_c`` relative to ``size_c s(b)``, shrunk toward 1 with ``scale_prior_h`` hours of
  pseudo-exposure; and each (cell, bin) rate, shrunk toward ``a_c size_c s(b)`` with
  ``prior_h`` hours.

The estimate of the running total now is the observed exact arrivals, plus the imputed
arrivals of the censored gaps, plus the expected arrivals since the cell's latest visit
``integral lambda_c``; a cell's first visit also adds the cars parked at the start
(``ArrivalsParams.start_cars``), which the running total counts. A censored gap that
ends with the cell empty (``count == 0``) is counted as the 0 cars it saw, unless
``ArrivalsParams.impute_empty``: the bin rates, averaged over days, over-impute a cell's
quiet spells several-fold. Its variance (for routing) is the Poisson variance of what a
visit would settle: the expected arrivals since the latest visit.

Tests: ``tests/engine/test_forecast_arrivals.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import gammainc

from skyquery.arrays import BoolArray, FloatArray, IntArray
from skyquery.engine.forecast.base import check_rows
from skyquery.engine.forecast.gaussian import SimpleGaussianParams, time_in_bins
from skyquery.errors import ParamError


@dataclass(frozen=True)
class ArrivalsParams:
    """Settings of :class:`Arrivals`.

    Parameters
    ----------
    bins_per_day : int
        Bins of local time of day with their own arrival rate.
    utc_offset_s : float
        Local time minus UTC, seconds (ignored when ``tz`` is set).
    tz : str or None
        IANA time zone whose local time the bins follow (``"Europe/Berlin"``).
    prior_h : float
        Pseudo-hours with which each (cell, bin) rate is shrunk toward the cell's scaled
        city profile.
    scale_prior_h : float
        Pseudo-hours with which each cell's scale is shrunk toward the city's rate per space.
    iters : int
        EM iterations.
    weekend : bool
        Separate rates for weekend days (Saturdays and Sundays, local), after the weekday
        bins.
    start_cars : bool
        With ``fit(..., start_s=...)``: whether a cell's first visit adds the cars parked at
        the start. The running total counts them, ``v0 + A``, and a first visit long after
        the start no longer sees them. True (the default): the first visit's ``count`` is
        imputed as ``p + E[A | A >= count - p]``, with ``p`` the cars parked at the start,
        estimated by :func:`start_cars`, rounded to whole cars and at most ``count``.
        False: ``E[A | A >= count]``, the arrivals alone. What it is worth on the parking
        city is measured in docs/scheduling.md ("The total, session 7").
    impute_empty : bool
        Whether a censored gap that ends with the cell empty (``count == new == 0``: the
        visit saw no car, so it says only ``A >= 0``) is imputed at its expected arrivals
        ``Lambda`` (True) or counted as the 0 cars it saw (False, the default). The fit
        uses such gaps either way (at ``Lambda`` they are neutral to it). A cell found
        empty is usually in a quiet spell that a time-of-day rate averaged over days does
        not know, so ``Lambda`` over-imputes it (measured in docs/scheduling.md, "The total,
        session 5").
    """

    bins_per_day: int = 6
    utc_offset_s: float = 0.0
    tz: str | None = None
    prior_h: float = 0.5
    scale_prior_h: float = 2.0
    iters: int = 15
    impute_empty: bool = False
    weekend: bool = False
    start_cars: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.start_cars, bool):
            raise ParamError(f"start_cars must be True or False, got {self.start_cars!r}")
        for name in ("prior_h", "scale_prior_h"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
                raise ParamError(f"{name} must be a finite number > 0, got {v!r}")
        if isinstance(self.iters, bool) or not (isinstance(self.iters, int) and self.iters >= 1):
            raise ParamError(f"iters must be an integer >= 1, got {self.iters!r}")
        if not isinstance(self.impute_empty, bool):
            raise ParamError(f"impute_empty must be True or False, got {self.impute_empty!r}")
        self.clock()  # checks bins_per_day, utc_offset_s, tz and weekend

    def clock(self) -> SimpleGaussianParams:
        """The time-of-day bins as ``SimpleGaussianParams`` (their offsets and bins)."""
        return SimpleGaussianParams(
            bins_per_day=self.bins_per_day,
            utc_offset_s=self.utc_offset_s,
            tz=self.tz,
            weekend=self.weekend,
        )


def exposure(t0_s: FloatArray, t1_s: FloatArray, params: ArrivalsParams) -> FloatArray:
    """Seconds of each interval ``[t0, t1]`` in each local time-of-day bin, ``(n, bins)``
    (``2 * bins`` with ``params.weekend``: the weekday bins, then the weekend ones).

    The local offset is the one at ``t0`` (an interval across a daylight-saving change is
    an hour off in its bins, not in its length).
    """
    t0 = np.asarray(t0_s, dtype=np.float64).reshape(-1)
    t1 = np.maximum(np.asarray(t1_s, dtype=np.float64).reshape(-1), t0)
    clock = params.clock()
    return time_in_bins(t0, t1, params.bins_per_day, clock.offsets_s(t0), params.weekend)


def expected_arrivals(
    rate_per_s: FloatArray, t0_s: FloatArray, t1_s: FloatArray, params: ArrivalsParams
) -> FloatArray:
    """Expected arrivals in ``[t0, t1]`` of cells with these per-bin rates ``(n, bins)``."""
    if not len(rate_per_s):
        return np.zeros(0)
    out: FloatArray = (rate_per_s * exposure(t0_s, t1_s, params)).sum(axis=1)
    return out


def start_cars(
    start_s: float,
    t_s: FloatArray,
    rows: IntArray,
    counts: FloatArray,
    n_cells: int,
    params: ArrivalsParams,
) -> FloatArray:
    """Each cell's cars parked at ``start_s``, estimated from its visits ``(n_cells,)``.

    ``rows`` are the visits' cell indices (``0 .. n_cells - 1``). The estimate is the mean
    count of the cell's visits in the start's bin of local time (the same day type with
    ``params.weekend``). A cell with no visit in that bin gets its smallest count seen.

    >>> p = ArrivalsParams(bins_per_day=4)  # 6-hour bins, UTC
    >>> t = np.array([3600.0, 86400.0 + 7200.0, 12 * 3600.0, 13 * 3600.0])
    >>> start_cars(0.0, t, np.array([0, 0, 1, 1]), np.array([4.0, 6.0, 9.0, 7.0]), 2, p)
    array([5., 7.])
    """

    def bin_of(x: FloatArray) -> IntArray:
        out: IntArray = np.argmax(exposure(x, x + 1.0, params), axis=1).astype(np.int64)
        return out

    b0 = int(bin_of(np.array([start_s]))[0])
    inb = bin_of(t_s) == b0
    n_in = np.bincount(rows[inb], minlength=n_cells)
    s_in = np.bincount(rows[inb], weights=counts[inb], minlength=n_cells)
    low = np.full(n_cells, np.inf)
    np.minimum.at(low, rows, counts)
    out: FloatArray = np.where(n_in > 0, s_in / np.maximum(n_in, 1), low)
    return out


def censored_mean(count: FloatArray, expected: FloatArray) -> FloatArray:
    """``E[A | A >= count]`` for ``A ~ Poisson(expected)`` (``count`` whole, >= 0).

    ``E[A 1{A >= c}] = lambda P(A >= c - 1)``, and ``P(A >= c)`` is the regularised lower
    incomplete gamma function ``P(c, lambda)``. Where both probabilities underflow (the
    count far above the expected arrivals) the answer is ``count`` itself.
    """
    c = np.maximum(np.round(np.asarray(count, dtype=np.float64)), 0.0)
    lam = np.maximum(np.asarray(expected, dtype=np.float64), 1e-12)
    tail_c = np.where(c >= 1, gammainc(np.maximum(c, 1.0), lam), 1.0)
    tail_c1 = np.where(c >= 2, gammainc(np.maximum(c - 1.0, 1.0), lam), 1.0)
    ok = tail_c > 1e-300
    ratio = np.where(ok, tail_c1 / np.where(ok, tail_c, 1.0), 0.0)
    out: FloatArray = np.where(ok, np.maximum(lam * ratio, c), np.maximum(c, lam))
    return out


def _cell_sums(rows: IntArray, values: FloatArray, n_cells: int) -> FloatArray:
    """Column sums of ``values`` ``(n, bins)`` per row index ``rows`` -> ``(n_cells, bins)``."""
    return np.stack(
        [
            np.bincount(rows, weights=values[:, b], minlength=n_cells)
            for b in range(values.shape[1])
        ],
        axis=1,
    )


@dataclass(frozen=True)
class ArrivalsFit:
    """The fitted rates: ``cells`` (sorted), ``rate_per_s`` ``(cells, bins)``, the city's
    rate per space and second ``city_per_space`` ``(bins,)``."""

    cells: IntArray
    rate_per_s: FloatArray
    city_per_space: FloatArray


class Arrivals:
    """Arrivals per cell from visits ``(t, cell, count, new)``; see the module docstring.

    Examples
    --------
    A cell seen with 10 cars, then 2 h later with 10 cars that are all new: the gap turned
    over, so its arrivals are imputed above 10, and the hour since the latest visit adds
    the fitted rate's hour of arrivals.

    >>> m = Arrivals().fit([0.0, 7200.0], [3, 3], [10.0, 10.0], [10.0, 10.0])
    >>> total, var = m.total([3], 10800.0)
    >>> bool(total[0] > 20.0), bool(var[0] > 0.0)
    (True, True)
    """

    def __init__(self, params: ArrivalsParams | None = None) -> None:
        self.params = params if params is not None else ArrivalsParams()
        self._fit: ArrivalsFit | None = None
        self._sum = np.zeros(0)
        self._last_t = np.zeros(0)
        self._last_count = np.zeros(0)

    def fit(
        self,
        times_s: ArrayLike,
        cell_ids: ArrayLike,
        counts: ArrayLike,
        new: ArrayLike,
        start_s: float | None = None,
    ) -> Arrivals:
        """Fit on every visit row so far (any order; one row per visit).

        With ``start_s`` (when counting began), a cell's first visit closes a gap from
        ``start_s`` in which every car it sees is new, so it is imputed like a turned-over
        gap, ``E[A | A >= count]`` under the fitted rates. With ``params.start_cars`` the
        cars parked at the start ``p`` are added, since the running total's truth counts
        them: ``p + E[A | A >= count - p]``. The first gap does not enter the fit. Without
        ``start_s`` the first visit counts its cars.
        """
        t, c, k = check_rows(times_s, cell_ids, counts)
        n = np.asarray(new, dtype=np.float64).reshape(-1)
        if n.shape != k.shape or not np.isfinite(n).all():
            raise ParamError(
                f"expected one finite new-car count per visit ({len(k)}), got {n.shape[0]}"
            )
        if (k < 0).any() or (n < 0).any() or (n > k + 1e-9).any():
            raise ParamError("expected 0 <= new <= count on every visit, got a row outside it")
        order = np.lexsort((t, c))
        t, c, k, n = t[order], c[order], k[order], n[order]
        cells, idx = np.unique(c, return_inverse=True)
        first = np.ones(len(c), bool)
        first[1:] = c[1:] != c[:-1]
        gap = ~first
        t0 = np.r_[0.0, t[:-1]][gap]
        e = exposure(t0, t[gap], self.params)
        size = np.zeros(len(cells))
        np.maximum.at(size, idx, k)
        size = np.maximum(size, 1.0)
        cens = gap & (n >= k)
        rate, city, imputed = self._em(idx[gap], e, n[gap], cens[gap], size)
        contrib = n.copy()
        contrib[gap] = imputed
        if not self.params.impute_empty:
            contrib[cens & (k <= 0)] = 0.0
        if start_s is not None:
            t_first = t[first]
            begin = np.minimum(float(start_s), t_first)
            lam0 = expected_arrivals(rate[idx[first]], begin, t_first, self.params)
            if self.params.start_cars:
                # The truth counts the cars parked at the start as arrivals: v0 + A, where
                # the first visit's count k is at most v0 + A. v0 is estimated from the
                # cell's visits at the start's time of day, in whole cars and at most k (a
                # visit soon after the start sees about v0 itself).
                v0 = start_cars(float(start_s), t, idx, k, len(cells), self.params)
                parked = np.minimum(np.round(v0[idx[first]]), k[first])
                contrib[first] = parked + censored_mean(k[first] - parked, lam0)
            else:
                contrib[first] = censored_mean(k[first], lam0)
        self._sum = np.bincount(idx, weights=contrib, minlength=len(cells)).astype(np.float64)
        last = np.ones(len(c), bool)
        last[:-1] = c[1:] != c[:-1]
        self._last_t, self._last_count = t[last], k[last]
        self._fit = ArrivalsFit(cells, rate, city)
        return self

    def _em(
        self, gi: IntArray, e: FloatArray, n: FloatArray, cens: BoolArray, size: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        p = self.params
        n_cells, nb = len(size), e.shape[1]
        k_scale, k_bin = p.scale_prior_h * 3600.0, p.prior_h * 3600.0
        rate = np.zeros((n_cells, nb))
        city = np.zeros(nb)
        imputed = n.copy()
        if not len(gi):
            return rate, city, imputed
        span = np.maximum(e.sum(axis=1, keepdims=True), 1e-9)
        share = e / span
        sized = e * size[gi, None]
        den = _cell_sums(gi, e, n_cells)  # exposure per (cell, bin): the same every iteration
        for _ in range(p.iters):
            alloc = imputed[:, None] * share
            city = alloc.sum(axis=0) / np.maximum(sized.sum(axis=0), 1e-9)
            mean_city = float(city.mean())
            got = np.bincount(gi, weights=imputed, minlength=n_cells)
            expect = np.bincount(gi, weights=(e * city[None, :]).sum(axis=1), minlength=n_cells)
            pseudo = k_scale * mean_city
            scale = (got + pseudo * size) / np.maximum(expect * size + pseudo * size, 1e-12)
            prior = scale[:, None] * size[:, None] * city[None, :]
            rate = (_cell_sums(gi, alloc, n_cells) + k_bin * prior) / (den + k_bin)
            part = rate[gi] * e
            lam = part.sum(axis=1)
            share = np.where(lam[:, None] > 0, part / np.maximum(lam, 1e-12)[:, None], e / span)
            imputed = np.where(cens, censored_mean(n, lam), n)
        return rate, city, imputed

    @property
    def fitted(self) -> ArrivalsFit | None:
        """The rates, once :meth:`fit` has run."""
        return self._fit

    def total(
        self, cell_ids: ArrayLike, now_s: float, horizon_s: float = 0.0
    ) -> tuple[FloatArray, FloatArray]:
        """Estimated arrivals so far (the running total at ``now_s``) and the variance
        ``horizon_s`` later; NaN for cells never visited.

        The mean is the exact arrivals plus the censored gaps' imputed arrivals plus the
        expected arrivals since the latest visit; the variance is the Poisson variance of
        the arrivals since the latest visit until ``now_s + horizon_s``.
        """
        known, ik, rate = self._rows(cell_ids)
        mean = np.full(len(known), np.nan)
        var = np.full(len(known), np.nan)
        t_last = self._last_t[ik]
        now = np.maximum(float(now_s), t_last)
        mean[known] = self._sum[ik] + expected_arrivals(rate, t_last, now, self.params)
        var[known] = expected_arrivals(rate, t_last, now + float(horizon_s), self.params)
        return mean, var

    def _rows(self, cell_ids: ArrayLike) -> tuple[BoolArray, IntArray, FloatArray]:
        """Which queried cells were visited, their rows in the fit, and their rates."""
        c = np.asarray(cell_ids, dtype=np.int64).reshape(-1)
        if self._fit is None or not len(self._fit.cells):
            return np.zeros(len(c), bool), np.zeros(0, np.int64), np.zeros((0, 1))
        cells = self._fit.cells
        i = np.minimum(np.searchsorted(cells, c), len(cells) - 1)
        known = cells[i] == c
        return known, i[known], self._fit.rate_per_s[i[known]]

    def excess(self, cell_ids: ArrayLike, t_s: float) -> FloatArray:
        """Expected arrivals a visit at ``t_s`` would miss, ``E[(A - c)+]``, NaN if unseen.

        ``A ~ Poisson(Lambda)`` are the arrivals since the cell's latest visit and ``c`` its
        count then (the count at ``t_s`` is unknown; the latest one stands in for it):
        ``E[(A - c)+] = Lambda P(A >= c) - c P(A >= c + 1)``.
        """
        known, ik, rate = self._rows(cell_ids)
        out = np.full(len(known), np.nan)
        t_last = self._last_t[ik]
        lam = expected_arrivals(rate, t_last, np.maximum(float(t_s), t_last), self.params)
        k = np.round(self._last_count[ik])
        lam = np.maximum(lam, 1e-12)
        at_least_k = np.where(k >= 1, gammainc(np.maximum(k, 1.0), lam), 1.0)
        above_k = gammainc(k + 1.0, lam)
        out[known] = np.maximum(lam * at_least_k - k * above_k, 0.0)
        return out
