"""SimpleGaussian: recovers known per-hour Gaussians, pools, and updates incrementally."""

from __future__ import annotations

import json

import numpy as np
import pytest

from skyquery.engine.forecast import (
    SimpleGaussian,
    SimpleGaussianParams,
    forecast_rates,
    model_from_state,
)
from skyquery.errors import ParamError

STEP_S = 900  # one observation every 15 minutes


def _series(days: int, mu_h: np.ndarray, sd_h: np.ndarray, seed: int) -> tuple:  # type: ignore[type-arg]
    """One cell observed every 15 min; the step ending in hour h is N(mu_h, sd_h^2)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, days * 86400 + 1, STEP_S, dtype=np.float64)
    hour = (((t[1:] + t[:-1]) / 2) % 86400 // 3600).astype(int)
    steps = rng.normal(mu_h[hour], sd_h[hour])
    return t, np.concatenate([[0.0], np.cumsum(steps)])


def test_recovers_per_hour_mean_and_variance() -> None:
    """120 days of 15-min steps N(mu_h, sd_h^2): drift and variance per second come back."""
    hours = np.arange(24)
    mu_h = 0.5 * np.sin(2 * np.pi * hours / 24)
    sd_h = 1.0 + 2.0 * (hours % 3)
    t, v = _series(120, mu_h, sd_h, seed=1)
    m = SimpleGaussian().fit(t, np.zeros(len(t), np.int64), v)
    drift, var = m.bin_params([0])
    # 480 steps per hour bin: the mean has standard error sd / sqrt(480), the variance
    # a relative one of sqrt(2 / 480) = 0.065, so rtol 0.25 is about 4 standard errors.
    assert np.all(np.abs(drift[0] * STEP_S - mu_h) <= 4 * sd_h / np.sqrt(480))
    np.testing.assert_allclose(var[0] * STEP_S, sd_h**2, rtol=0.25)


def test_constant_cell_has_zero_variance_and_exact_mean() -> None:
    """A cell that rises by exactly 2 per step predicts +2 per step with variance 0."""
    t = np.arange(0, 3 * 86400, STEP_S, dtype=np.float64)
    v = 2.0 * np.arange(len(t))
    m = SimpleGaussian().fit(t, np.full(len(t), 7), v)
    mean, var = m.predict([7], t[-1] + 2 * STEP_S, t[-1], v[-1])
    assert mean[0] == pytest.approx(v[-1] + 4.0, abs=1e-9)
    assert var[0] == 0.0


def test_rush_hour_has_higher_variance() -> None:
    """Noise only 7-9h: a 1-hour forecast ending 9:00 has far more variance than one at 4:00."""
    sd_h = np.where((np.arange(24) >= 7) & (np.arange(24) < 9), 3.0, 0.2)
    t, v = _series(30, np.zeros(24), sd_h, seed=2)
    m = SimpleGaussian().fit(t, np.zeros(len(t), np.int64), v)
    day = 40 * 86400.0
    _, var = m.predict(
        [0, 0], [day + 9 * 3600, day + 4 * 3600], [day + 8 * 3600, day + 3 * 3600], 0
    )
    # Hand value: 4 steps of variance sd^2 each.
    assert var[0] == pytest.approx(4 * 9.0, rel=0.25)
    assert var[1] == pytest.approx(4 * 0.04, rel=0.25)


def test_variance_adds_over_bins_and_grows_with_time() -> None:
    """From 3:00 to 10:00 the variance is the sum of the hours' variances (hand sum)."""
    sd_h = np.where((np.arange(24) >= 7) & (np.arange(24) < 9), 3.0, 0.2)
    t, v = _series(30, np.zeros(24), sd_h, seed=2)
    m = SimpleGaussian().fit(t, np.zeros(len(t), np.int64), v)
    _, var_h = m.bin_params([0])
    day = 40 * 86400.0
    _, var = m.predict([0], day + 10 * 3600, day + 3 * 3600, 0.0)
    assert var[0] == pytest.approx(var_h[0, 3:10].sum() * 3600, rel=1e-12)


def test_fit_all_at_once_equals_incremental_updates_exactly() -> None:
    """Three batches give bit-identical sums and predictions to one fit (integer data)."""
    rng = np.random.default_rng(5)
    n = 600
    t = np.sort(rng.integers(0, 10 * 86400, n)).astype(np.float64)
    cells = rng.integers(0, 4, n)
    v = rng.integers(0, 30, n).astype(np.float64)
    once = SimpleGaussian().fit(t, cells, v)
    inc = SimpleGaussian()
    for part in np.array_split(np.arange(n), 3):
        inc.update(t[part], cells[part], v[part])
    np.testing.assert_array_equal(once.stats, inc.stats)
    q = np.arange(4)
    a = once.predict(q, 11 * 86400.0, 10 * 86400.0, 5.0)
    b = inc.predict(q, 11 * 86400.0, 10 * 86400.0, 5.0)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_pooling_fallback_and_state_round_trip() -> None:
    """A cell with 2 differences borrows the pooled estimate; JSON state round-trips."""
    t, v = _series(5, np.zeros(24), np.ones(24), seed=3)
    sparse_t = np.array([0.0, 900.0, 1800.0])
    m = SimpleGaussian().fit(
        np.concatenate([t, sparse_t]),
        np.concatenate([np.zeros(len(t), np.int64), np.ones(3, np.int64)]),
        np.concatenate([v, [0.0, 10.0, 20.0]]),
    )
    _, var = m.bin_params([0, 1, 99])
    # Cell 1 alone would say variance 0; it has < 5 differences, so it falls back to the
    # pool of hour 0, which is cell 0's hour 0 plus cell 1's two differences.
    assert var[1, 0] > 0
    assert var[1, 5] == var[2, 5]  # an unknown cell uses the same pools
    back = model_from_state(json.loads(json.dumps(m.state_dict())))
    np.testing.assert_array_equal(back.bin_params([0, 1])[1], m.bin_params([0, 1])[1])
    rates, preds = forecast_rates(back, [0, 1, 99], 5 * 86400.0 + 3600)
    assert np.isnan(rates[2]) and np.isnan(preds[2])
    # Cell 1 was last seen 5 days earlier than cell 0, so it is far less certain.
    assert rates[1] > rates[0] > 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"bins_per_day": 7}, "bins_per_day must be a whole divisor of 86400, got 7"),
        ({"min_samples": 1}, "min_samples must be an integer >= 2, got 1"),
        ({"prior_var_per_s": -1.0}, "prior_var_per_s must be >= 0, got -1.0"),
    ],
)
def test_params_are_checked(kwargs: dict[str, object], match: str) -> None:
    """Bad parameters fail at construction."""
    with pytest.raises(ParamError, match=match):
        SimpleGaussianParams(**kwargs)  # type: ignore[arg-type]


def test_out_of_order_batches_and_bad_rows_are_errors() -> None:
    """A batch older than a cell's last observation, or ragged columns, is a ParamError."""
    m = SimpleGaussian().fit([0.0, 900.0], [1, 1], [0.0, 1.0])
    with pytest.raises(ParamError, match="expected observations of cell 1 after its last one"):
        m.update([100.0], [1], [3.0])
    with pytest.raises(ParamError, match="got 2, 1 and 2"):
        m.update([1.0, 2.0], [1], [1.0, 2.0])
    with pytest.raises(ParamError, match="at or after the last observation"):
        m.predict([1], 0.0, 900.0, 1.0)
