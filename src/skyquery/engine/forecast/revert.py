"""``MeanRevert`` and ``TwoState``: a cell's value relaxes from its last observation toward
the cell's own time-of-day profile.

Model. Each cell ``c`` has a level profile ``mu_c(t)`` over the local time of day and a
decay time ``theta_c``. The deviation from the profile, ``x = v - mu_c(t)``, decays like an
Ornstein-Uhlenbeck process: from the last observation ``(t0, v0)``, with
``rho = exp(-(t - t0) / theta_c)``::

    mean(t) = mu_c(t) + (v0 - mu_c(t0)) * rho
    var(t)  = V_c * (1 - rho^2)                      (MeanRevert; TwoState by default)
    var(t)  = p (1 - p),  p = clip(mean(t), 0, 1)     (TwoState, binary_var="bernoulli")

``V_c`` is the cell's stationary variance of the deviation. So, unlike a random walk, the
variance saturates with the time since the last visit, and the mean far from a visit is
the cell's usual level at that time of day. For a binary series (``TwoState``), ``mean``
(clipped to ``[0, 1]``)
is the probability that the value is 1: with a constant profile ``pi`` it is exactly a
two-state Markov chain with switching rates ``a = pi / theta`` (0 to 1) and
``b = (1 - pi) / theta`` (1 to 0), whose ``P(1 at t | v0) = pi + (v0 - pi) e^{-(a+b)(t-t0)}``;
a time-of-day profile makes ``pi`` follow the day. A cell that never changed has
``p`` 0 or 1.

Defaults: ``prior_n`` 0.25, decay times 8-64 h, six interpolated bins; how they were chosen
on the parking data, and what they were measured against, is in docs/scheduling.md
("Probes (session 3)").

Fit. Every observation row ``(t, v)`` of a cell is kept (the state is the rows).

* Profile: ``bins_per_day`` bins of local time; with ``interpolate`` the profile is
  piecewise linear between the bin centres and each row counts for its two nearest centres
  with the linear weights ``w`` (else for its own bin, ``w = 1``). Per (cell, bin):
  ``n_cb = sum w``, ``s_cb = sum w v``. The cell mean is ``m_c = s_c / n_c`` (all its
  rows); the city's shape is ``r_b = (sum_rows w v / m_c + k) / (sum_rows w + k)`` (rows of
  cells with ``m_c > 0``; ``r_b = 1``: no shape); the profile, shrunk toward the cell's mean
  shaped by the city, is ``mu_cb = (s_cb + k m_c r_b) / (n_cb + k)``, ``k = prior_n``
  (clipped to ``[0, 1]`` for ``TwoState``).
* Stationary variance, shrunk toward the city's variance relative to the squared mean:
  ``V_c = (sum_c x^2 + k q m_c^2) / (n_c + k)`` with ``q = sum_rows x^2 / sum_rows m_c^2``.
* Decay time: each pair of consecutive rows of a cell, ``(x0, x1, dt)``, scores every
  candidate ``theta`` of ``decay_grid_h`` by its squared one-step error
  ``(x1 - x0 e^{-dt/theta})^2 / V_c``; a cell takes the candidate with the least
  ``sum_c + k * (city mean per pair)``. A cell with no pair, or no variance, gets the city's
  best candidate.

Unknown cells (no rows) predict their last value with ``prior_var``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from skyquery.engine.forecast.base import (
    Differences,
    FloatArray,
    ForecastModel,
    IntArray,
    LastObs,
    broadcast_query,
    check_rows,
)
from skyquery.engine.forecast.gaussian import SimpleGaussianParams
from skyquery.errors import ParamError
from skyquery.units import DAY_S

#: Decay-time candidates, hours (``MeanRevertParams.decay_grid_h``). Nothing shorter than
#: 8 h: drones revisit a cell every few hours at best, and a grid that reaches down to
#: 0.5 h lets sparse visits pick a decay so short that the forecast jumps to a noisy
#: profile at once (measured in docs/scheduling.md).
DECAY_GRID_H: tuple[float, ...] = (8.0, 16.0, 32.0, 64.0)
#: ``TwoState``'s variances (``MeanRevertParams.binary_var``).
BINARY_VARS: tuple[str, ...] = ("deviation", "bernoulli")


@dataclass(frozen=True)
class MeanRevertParams:
    """Parameters of :class:`MeanRevert` and :class:`TwoState`.

    Parameters
    ----------
    bins_per_day : int
        Time-of-day bins of the level profile (6: four-hour bins).
    interpolate : bool
        Piecewise-linear profile between bin centres (else a step per bin).
    prior_n : float
        Pseudo-count ``k`` of every shrinkage (> 0).
    decay_grid_h : tuple of float
        Candidate decay times, hours (each > 0).
    prior_var : float
        Variance of a cell with no rows (>= 0).
    utc_offset_s : float
        Local time minus UTC, seconds (ignored when ``tz`` is set).
    tz : str or None
        IANA time zone whose local time the bins follow (``"Europe/Berlin"``).
    binary_var : {"deviation", "bernoulli"}
        ``TwoState``'s variance: ``MeanRevert``'s ``V_c (1 - rho^2)`` (the default: it
        stays above 0 for a cell that has not changed yet, through the shrinkage, so
        routing by it keeps checking such cells), or ``p (1 - p)``.
    """

    bins_per_day: int = 6
    interpolate: bool = True
    prior_n: float = 0.25
    decay_grid_h: tuple[float, ...] = DECAY_GRID_H
    prior_var: float = 1.0
    utc_offset_s: float = 0.0
    tz: str | None = None
    binary_var: str = "deviation"

    def __post_init__(self) -> None:
        # The time-of-day checks (bins, offset, zone) are SimpleGaussianParams'.
        self.clock()
        if not isinstance(self.interpolate, bool):
            raise ParamError(f"interpolate must be True or False, got {self.interpolate!r}")
        k = self.prior_n
        if isinstance(k, bool) or not (isinstance(k, int | float) and np.isfinite(k) and k > 0):
            raise ParamError(f"prior_n must be a finite number > 0, got {k!r}")
        g = tuple(self.decay_grid_h)
        if not g or not all(
            isinstance(x, int | float) and not isinstance(x, bool) and np.isfinite(x) and x > 0
            for x in g
        ):
            raise ParamError(f"decay_grid_h must be finite hours > 0, got {self.decay_grid_h!r}")
        object.__setattr__(self, "decay_grid_h", tuple(float(x) for x in g))
        if self.binary_var not in BINARY_VARS:
            raise ParamError(
                f"binary_var must be one of {list(BINARY_VARS)}, got {self.binary_var!r}"
            )
        if not (np.isfinite(self.prior_var) and self.prior_var >= 0):
            raise ParamError(f"prior_var must be a finite number >= 0, got {self.prior_var!r}")

    def clock(self) -> SimpleGaussianParams:
        """The time-of-day settings, as :class:`SimpleGaussianParams` (for its offsets)."""
        return SimpleGaussianParams(
            bins_per_day=self.bins_per_day, utc_offset_s=self.utc_offset_s, tz=self.tz
        )


def bin_weights(t_s: FloatArray, params: MeanRevertParams) -> tuple[IntArray, IntArray, FloatArray]:
    """Each time's two profile bins and the weight of the second: ``(lo, hi, w)``.

    With ``interpolate`` the profile value at ``t`` is ``(1 - w) mu[lo] + w mu[hi]``, the
    linear interpolation between the centres of the bins around ``t``'s local time of day;
    without it ``lo == hi`` is ``t``'s bin and ``w = 0``.

    Examples
    --------
    Four bins (centres at 3, 9, 15 and 21 h of UTC): 6 h is half way from bin 0 to bin 1,
    and 1 h lies between the last bin and the first.

    >>> p = MeanRevertParams(bins_per_day=4)
    >>> lo, hi, w = bin_weights(np.array([6 * 3600.0, 3600.0]), p)
    >>> lo.tolist(), hi.tolist(), w.tolist()
    ([0, 3], [1, 0], [0.5, 0.6666666666666666])
    """
    t = np.asarray(t_s, dtype=np.float64)
    clock = params.clock()
    nb = params.bins_per_day
    width = DAY_S / nb
    u = np.mod(t + clock.offsets_s(t), DAY_S) / width
    if not params.interpolate:
        b = np.minimum(np.floor(u).astype(np.int64), nb - 1)
        return b, b, np.zeros(t.shape)
    u = u - 0.5
    f = np.floor(u)
    lo = np.mod(f, nb).astype(np.int64)
    return lo, np.mod(lo + 1, nb), u - f


@dataclass(frozen=True)
class RevertFit:
    """A fitted profile per cell: ``cell`` (sorted), ``mu`` (cells, bins), ``var``, ``theta_s``."""

    cell: IntArray
    mu: FloatArray
    var: FloatArray
    theta_s: FloatArray
    city_theta_s: float


def _profile_at(mu: FloatArray, ci: IntArray, t_s: FloatArray, p: MeanRevertParams) -> FloatArray:
    lo, hi, w = bin_weights(t_s, p)
    out: FloatArray = (1.0 - w) * mu[ci, lo] + w * mu[ci, hi]
    return out


def fit_revert(
    t_s: FloatArray, cell: IntArray, value: FloatArray, p: MeanRevertParams, binary: bool
) -> RevertFit:
    """Profiles, stationary variances and decay times from all rows (module docstring)."""
    k = float(p.prior_n)
    nb = p.bins_per_day
    cells, ci = np.unique(cell, return_inverse=True)
    nc = len(cells)
    lo, hi, w = bin_weights(t_s, p)
    flat = np.concatenate([ci * nb + lo, ci * nb + hi])
    wt = np.concatenate([1.0 - w, w])
    vv = np.concatenate([value, value])
    n_cb = np.bincount(flat, wt, nc * nb).reshape(nc, nb)
    s_cb = np.bincount(flat, wt * vv, nc * nb).reshape(nc, nb)
    n_c = np.bincount(ci, minlength=nc).astype(np.float64)
    m_c = np.bincount(ci, value, nc) / np.maximum(n_c, 1.0)
    m_row = np.concatenate([m_c[ci], m_c[ci]])
    ok = m_row > 0
    rel = np.where(ok, vv / np.where(ok, m_row, 1.0), 0.0)
    bins2 = np.concatenate([lo, hi])
    r_b = (np.bincount(bins2[ok], (wt * rel)[ok], nb) + k) / (
        np.bincount(bins2[ok], wt[ok], nb) + k
    )
    mu = (s_cb + k * m_c[:, None] * r_b[None, :]) / (n_cb + k)
    if binary:
        mu = np.clip(mu, 0.0, 1.0)
    x = value - _profile_at(mu, ci, t_s, p)
    m2 = float((m_c[ci] ** 2).sum())
    q = float((x**2).sum()) / m2 if m2 > 0 else 0.0
    var = (np.bincount(ci, x**2, nc) + k * q * m_c**2) / (n_c + k)
    # Decay times from consecutive rows of each cell.
    order = np.lexsort((t_s, ci))
    c_o, t_o, x_o = ci[order], t_s[order], x[order]
    pair = (c_o[1:] == c_o[:-1]) & (t_o[1:] > t_o[:-1])
    pc = c_o[1:][pair]
    dt = (t_o[1:] - t_o[:-1])[pair]
    x0, x1 = x_o[:-1][pair], x_o[1:][pair]
    grid_s = np.asarray(p.decay_grid_h) * 3600.0
    has_var = var[pc] > 0
    err = (x1[None, :] - x0[None, :] * np.exp(-dt[None, :] / grid_s[:, None])) ** 2
    err = np.where(has_var[None, :], err / np.where(has_var, var[pc], 1.0)[None, :], 0.0)
    n_used = int(has_var.sum())
    city = err.sum(1) / n_used if n_used else np.zeros(len(grid_s))
    city_best = int(np.argmin(city))
    per_cell = np.stack([np.bincount(pc, e, nc) for e in err], axis=1)  # (cells, grid)
    n_pairs = np.bincount(pc[has_var], minlength=nc)
    best = np.argmin(per_cell + k * city[None, :], axis=1)
    best = np.where((n_pairs > 0) & (var > 0), best, city_best)
    return RevertFit(cells, mu, var, grid_s[best], float(grid_s[city_best]))


class MeanRevert(ForecastModel):
    """Per-cell deviation from a time-of-day level profile that decays (Ornstein-Uhlenbeck).

    Examples
    --------
    One cell seen at 0 h, 6 h, 12 h and 18 h with values 10, 20, 10, 20 (no shrinkage to
    speak of, four bins and no interpolation: the profile is the values themselves, and the
    deviations are 0):

    >>> import numpy as np
    >>> p = MeanRevertParams(bins_per_day=4, interpolate=False, prior_n=1e-9)
    >>> t = np.array([0.0, 6.0, 12.0, 18.0]) * 3600
    >>> m = MeanRevert(p).fit(t, np.zeros(4, int), [10.0, 20.0, 10.0, 20.0])
    >>> mean, var = m.predict([0], [30 * 3600.0], [18 * 3600.0], [20.0])
    >>> round(float(mean[0]), 6), round(float(var[0]), 6)
    (20.0, 0.0)
    """

    name: ClassVar[str] = "MeanRevert"
    #: Binary series (probabilities, variance p(1-p)).
    binary: ClassVar[bool] = False

    def __init__(self, params: MeanRevertParams | None = None) -> None:
        super().__init__()
        self.params = params or MeanRevertParams()
        self._reset()

    def _reset(self) -> None:
        self.rows_t: FloatArray = np.empty(0)
        self.rows_c: IntArray = np.empty(0, np.int64)
        self.rows_v: FloatArray = np.empty(0)
        self._fit: RevertFit | None = None

    def update(self, times_s: ArrayLike, cell_ids: ArrayLike, values: ArrayLike) -> MeanRevert:
        """Add observation rows; they must not predate a cell's last (see the base class)."""
        t, c, v = check_rows(times_s, cell_ids, values)
        super().update(t, c, v)
        self.rows_t = np.concatenate([self.rows_t, t])
        self.rows_c = np.concatenate([self.rows_c, c])
        self.rows_v = np.concatenate([self.rows_v, v])
        self._fit = None
        return self

    def _absorb(self, diffs: Differences) -> None:
        # The model is fitted on the rows themselves (kept by ``update``), lazily.
        return None

    def fitted(self) -> RevertFit | None:
        """The fit on every row so far (None: no rows)."""
        if self._fit is None and len(self.rows_t):
            self._fit = fit_revert(self.rows_t, self.rows_c, self.rows_v, self.params, self.binary)
        return self._fit

    def predict(
        self,
        cell_ids: ArrayLike,
        t_s: ArrayLike,
        last_obs_t_s: ArrayLike,
        last_value: ArrayLike,
    ) -> tuple[FloatArray, FloatArray]:
        """Predictive ``(mean, variance)`` at ``t_s`` from the last observation."""
        c, t, t0, v0 = broadcast_query(cell_ids, t_s, last_obs_t_s, last_value)
        mean = v0.copy()
        var = np.full(len(c), float(self.params.prior_var))
        f = self.fitted()
        if f is None or not len(c):
            return mean, var
        i = np.minimum(np.searchsorted(f.cell, c), len(f.cell) - 1)
        known = f.cell[i] == c
        ik = i[known]
        rho = np.exp(-(t[known] - t0[known]) / f.theta_s[ik])
        mu_t = _profile_at(f.mu, ik, t[known], self.params)
        mu_0 = _profile_at(f.mu, ik, t0[known], self.params)
        mean[known] = mu_t + (v0[known] - mu_0) * rho
        if self.binary:
            prob = np.clip(mean, 0.0, 1.0)
            mean = np.where(known, prob, mean)
        if self.binary and self.params.binary_var == "bernoulli":
            var[known] = prob[known] * (1.0 - prob[known])
        else:
            var[known] = f.var[ik] * (1.0 - rho**2)
        return mean, var

    def state_dict(self) -> dict[str, Any]:
        """Parameters, the observation rows and the last observations, as lists."""
        params = asdict(self.params)
        params["decay_grid_h"] = list(self.params.decay_grid_h)
        return {
            "model": self.name,
            "params": params,
            "rows": {
                "t_s": self.rows_t.tolist(),
                "cell": self.rows_c.tolist(),
                "value": self.rows_v.tolist(),
            },
            "last": self.last.to_state(),
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> MeanRevert:
        """Rebuild from :meth:`state_dict`."""
        params = dict(state["params"])
        params["decay_grid_h"] = tuple(params["decay_grid_h"])
        m = cls(MeanRevertParams(**params))
        rows = state["rows"]
        m.rows_t = np.asarray(rows["t_s"], dtype=np.float64)
        m.rows_c = np.asarray(rows["cell"], dtype=np.int64)
        m.rows_v = np.asarray(rows["value"], dtype=np.float64)
        m.last = LastObs.from_state(state["last"])
        return m


class TwoState(MeanRevert):
    """A binary series per cell: ``P(1)`` relaxes from the last value to a time-of-day profile.

    The forecast (mean) is the probability that the value is 1; the variance is
    ``MeanRevert``'s (``binary_var="deviation"``) or ``p (1 - p)`` (``"bernoulli"``).

    Examples
    --------
    A cell that was 0 at every visit (in a city of such cells) forecasts 0 with no variance:

    >>> import numpy as np
    >>> m = TwoState().fit(np.arange(5) * 3600.0, np.zeros(5, int), np.zeros(5))
    >>> mean, var = m.predict([0], [10 * 3600.0], [4 * 3600.0], [0.0])
    >>> float(mean[0]), float(var[0])
    (0.0, 0.0)
    """

    name: ClassVar[str] = "TwoState"
    binary: ClassVar[bool] = True
