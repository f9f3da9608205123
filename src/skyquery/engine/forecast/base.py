"""What every forecast model shares: the observation rows, their per-cell differences, and
the interface the engine's ``ForecastRates`` calls.

The paper (§5.3) fits a model per cell on the *differences* of the cell's observed series,
``o2 - o1, ..., on - o(n-1)``, and predicts the value now as a distribution; the priority
rate is that distribution's variance. Cells are observed at irregular times, so each
difference comes with the interval it spans: ``(cell, t0_s, t1_s, d)``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from skyquery.arrays import FloatArray, IntArray
from skyquery.errors import ParamError


def check_rows(
    times_s: ArrayLike, cell_ids: ArrayLike, values: ArrayLike
) -> tuple[FloatArray, IntArray, FloatArray]:
    """Observation rows as three equal-length columns, finite, with integer cell ids."""
    t = np.asarray(times_s, dtype=np.float64).reshape(-1)
    c_raw = np.asarray(cell_ids).reshape(-1)
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if not (len(t) == len(c_raw) == len(v)):
        raise ParamError(
            f"expected equal-length times, cell ids and values, got {len(t)}, {len(c_raw)} "
            f"and {len(v)}"
        )
    if len(c_raw) and not np.issubdtype(c_raw.dtype, np.integer):
        raise ParamError(f"expected integer cell ids, got dtype {c_raw.dtype}")
    if not (np.isfinite(t).all() and np.isfinite(v).all()):
        raise ParamError("expected finite times and values, got NaN or infinity")
    return t, c_raw.astype(np.int64), v


@dataclass(frozen=True)
class Differences:
    """Consecutive-observation differences, as columns sorted by cell then time.

    Attributes
    ----------
    cell : ndarray of int
    t0_s, t1_s : ndarray of float
        The interval each difference spans (``t1_s > t0_s``).
    d : ndarray of float
        ``value(t1) - value(t0)``.
    """

    cell: IntArray
    t0_s: FloatArray
    t1_s: FloatArray
    d: FloatArray

    def __len__(self) -> int:
        return len(self.cell)


@dataclass(frozen=True)
class LastObs:
    """The latest observation of each cell: ``cell`` (sorted, unique), ``t_s``, ``value``."""

    cell: IntArray
    t_s: FloatArray
    value: FloatArray

    @staticmethod
    def empty() -> LastObs:
        """No observations."""
        return LastObs(np.empty(0, np.int64), np.empty(0), np.empty(0))

    def lookup(self, cell_ids: ArrayLike) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """``(t_s, value, known)`` of each queried cell; NaN where the cell is unknown."""
        c = np.asarray(cell_ids, dtype=np.int64).reshape(-1)
        if not len(self.cell):
            nan = np.full(len(c), np.nan)
            return nan, nan.copy(), np.zeros(len(c), bool)
        i = np.minimum(np.searchsorted(self.cell, c), len(self.cell) - 1)
        known = self.cell[i] == c
        return (
            np.where(known, self.t_s[i], np.nan),
            np.where(known, self.value[i], np.nan),
            known,
        )

    def to_state(self) -> dict[str, list[float] | list[int]]:
        """Plain lists, for JSON."""
        return {"cell": self.cell.tolist(), "t_s": self.t_s.tolist(), "value": self.value.tolist()}

    @staticmethod
    def from_state(state: dict[str, Any]) -> LastObs:
        """Inverse of :meth:`to_state`."""
        return LastObs(
            np.asarray(state["cell"], dtype=np.int64),
            np.asarray(state["t_s"], dtype=np.float64),
            np.asarray(state["value"], dtype=np.float64),
        )


def differences(
    times_s: FloatArray, cell_ids: IntArray, values: FloatArray, last: LastObs
) -> tuple[Differences, LastObs]:
    """The differences that new rows add, given each cell's last observation so far.

    Rows of one cell at the same time add no difference (the later row's value is kept).

    Raises
    ------
    ParamError
        When a row is older than the last stored observation of its cell: batches must
        come in time order per cell.
    """
    lt, _, known = last.lookup(cell_ids)
    older = known & (times_s < lt)
    if older.any():
        i = int(np.flatnonzero(older)[0])
        raise ParamError(
            f"expected observations of cell {int(cell_ids[i])} after its last one at "
            f"t={lt[i]!r} s, got t={times_s[i]!r} s"
        )
    c = np.concatenate([last.cell, cell_ids])
    t = np.concatenate([last.t_s, times_s])
    v = np.concatenate([last.value, values])
    # Stored rows first among equal (cell, time): a stable sort keeps that order.
    order = np.lexsort((t, c))
    c, t, v = c[order], t[order], v[order]
    same = c[1:] == c[:-1]
    pair = same & (t[1:] > t[:-1])
    diffs = Differences(c[1:][pair], t[:-1][pair], t[1:][pair], v[1:][pair] - v[:-1][pair])
    # A row that repeats its predecessor's time replaces it as the "previous" observation
    # only for later rows; drop the repeated one's difference (done above) and keep the
    # latest row of each cell as its new last observation.
    is_last = np.ones(len(c), bool)
    is_last[:-1] = ~same
    return diffs, LastObs(c[is_last], t[is_last], v[is_last])


class ForecastModel(ABC):
    """A per-cell forecaster of a sparsely observed series, fitted on its differences.

    Subclasses implement :meth:`_absorb` (take new differences), :meth:`predict`, and the
    ``state_dict`` / ``from_state`` pair.
    """

    #: The name the DSL uses (``ForecastRates(raw, SimpleGaussian)``).
    name: ClassVar[str]

    def __init__(self) -> None:
        self.last = LastObs.empty()

    def fit(self, times_s: ArrayLike, cell_ids: ArrayLike, values: ArrayLike) -> ForecastModel:
        """Forget everything and fit on these observation rows (any order)."""
        self._reset()
        self.last = LastObs.empty()
        return self.update(times_s, cell_ids, values)

    def update(self, times_s: ArrayLike, cell_ids: ArrayLike, values: ArrayLike) -> ForecastModel:
        """Add observation rows (e.g. one flight's); they must not predate a cell's last."""
        t, c, v = check_rows(times_s, cell_ids, values)
        diffs, self.last = differences(t, c, v, self.last)
        self._absorb(diffs)
        return self

    @abstractmethod
    def _reset(self) -> None: ...

    @abstractmethod
    def _absorb(self, diffs: Differences) -> None: ...

    @abstractmethod
    def predict(
        self,
        cell_ids: ArrayLike,
        t_s: ArrayLike,
        last_obs_t_s: ArrayLike,
        last_value: ArrayLike,
    ) -> tuple[FloatArray, FloatArray]:
        """Predictive ``(mean, variance)`` of each cell's value at ``t_s``.

        Parameters
        ----------
        cell_ids : array of int, (q,)
        t_s : array of float, (q,) or scalar
            When to predict (Unix seconds).
        last_obs_t_s, last_value : array of float, (q,) or scalar
            The cell's last observation before ``t_s``.
        """

    @abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to rebuild the model, as JSON-able values."""

    @classmethod
    @abstractmethod
    def from_state(cls, state: dict[str, Any]) -> ForecastModel:
        """Rebuild a model from :meth:`state_dict`'s output."""


def broadcast_query(
    cell_ids: ArrayLike, t_s: ArrayLike, last_obs_t_s: ArrayLike, last_value: ArrayLike
) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """Query columns broadcast to one length; ``t_s`` must not precede ``last_obs_t_s``."""
    c = np.asarray(cell_ids, dtype=np.int64).reshape(-1)
    t, t0, v = (
        np.broadcast_to(np.asarray(a, dtype=np.float64), c.shape).copy()
        for a in (t_s, last_obs_t_s, last_value)
    )
    bad = ~(t >= t0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ParamError(
            f"expected a prediction time at or after the last observation, got t={t[i]!r} s "
            f"before t0={t0[i]!r} s for cell {int(c[i])}"
        )
    return c, t, t0, v


def forecast_rates(
    model: ForecastModel, cell_ids: ArrayLike, t_s: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """``ForecastRates``: ``(rates, predictions)`` of cells at ``t_s`` from their last obs.

    The rate is the predictive variance of the value since the cell's last observation
    and the prediction its mean. Cells never observed get NaN in both.
    """
    c = np.asarray(cell_ids, dtype=np.int64).reshape(-1)
    t = np.broadcast_to(np.asarray(t_s, dtype=np.float64), c.shape)
    t0, v0, known = model.last.lookup(c)
    rates = np.full(len(c), np.nan)
    preds = np.full(len(c), np.nan)
    if known.any():
        mean, var = model.predict(c[known], t[known], t0[known], v0[known])
        rates[known], preds[known] = var, mean
    return rates, preds
