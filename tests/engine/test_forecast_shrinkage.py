"""SimpleGaussian's empirical-Bayes shrinkage, local-time bins and weekend split."""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np
import pytest

from skyquery.engine.forecast import SimpleGaussian, SimpleGaussianParams
from skyquery.engine.forecast.gaussian import bin_of, shrunk_params, time_in_bins
from skyquery.errors import ParamError


def _ts(text: str) -> float:
    return datetime.fromisoformat(text).replace(tzinfo=UTC).timestamp()


def _sums(cells: int, bins: int, rows: list[tuple[int, int, float]]) -> np.ndarray:  # type: ignore[type-arg]
    """The six sums of differences ``(cell, bin, d)``, each spanning one second."""
    out = np.zeros((cells, bins, 6))
    for c, b, d in rows:
        out[c, b] += [1.0, 1.0, 1.0, d, d * d, d]
    return out


# Cell 0: bin 0 sees d = 0, 2, 4 and bin 1 sees 1, 3; cell 1: bin 0 sees 10, 14.
ROWS = [(0, 0, 0.0), (0, 0, 2.0), (0, 0, 4.0), (0, 1, 1.0), (0, 1, 3.0), (1, 0, 10.0), (1, 0, 14.0)]


def test_shrinkage_matches_hand_computed_values() -> None:
    """Each level is (dof * own + k * prior) / (dof + k), with moments computed by hand."""
    k = 2.0
    stats = _sums(2, 2, ROWS)
    drift, var = shrunk_params(stats, stats, 1.0, k)
    # Hand moments (dt = 1 s, so the variance is the sample variance, dof = n - 1):
    v_all = (326 - 34**2 / 7) / 6  # all seven differences
    v_bin = [(4 * 34 + k * v_all) / (4 + k), (1 * 2 + k * v_all) / (1 + k)]  # bins: 34 and 2
    v_cell = [(4 * 2.5 + k * v_all) / (4 + k), (1 * 8 + k * v_all) / (1 + k)]  # cells: 2.5, 8
    prior = [[vc * vb / v_all for vb in v_bin] for vc in v_cell]
    expect_var = [
        [(2 * 4 + k * prior[0][0]) / (2 + k), (1 * 2 + k * prior[0][1]) / (1 + k)],
        [(1 * 8 + k * prior[1][0]) / (1 + k), prior[1][1]],  # cell 1 never seen in bin 1
    ]
    np.testing.assert_allclose(var, expect_var, rtol=1e-12)
    # Drift shrinks toward no drift at the cell level: cell 0 has mean 2 from 5 differences.
    d_cell0 = 5 * 2 / (5 + k)
    d_cell1 = 2 * 12 / (2 + k)
    expect_drift = [
        [(3 * 2 + k * d_cell0) / (3 + k), (2 * 2 + k * d_cell0) / (2 + k)],
        [(2 * 12 + k * d_cell1) / (2 + k), d_cell1],
    ]
    np.testing.assert_allclose(drift, expect_drift, rtol=1e-12)


def test_unknown_cell_gets_the_bins_city_wide_variance_and_no_drift() -> None:
    """A cell with no data: its variance per bin is the shrunk city-wide bin variance."""
    k = 2.0
    stats = _sums(2, 2, ROWS)
    v_all = (326 - 34**2 / 7) / 6
    drift, var = shrunk_params(np.zeros((1, 2, 6)), stats, 1.0, k)
    np.testing.assert_allclose(
        var[0], [(4 * 34 + k * v_all) / (4 + k), (2 + k * v_all) / (1 + k)], rtol=1e-12
    )
    assert drift.tolist() == [[0.0, 0.0]]


def test_shrink_model_predicts_the_last_value_for_an_always_empty_cell() -> None:
    """An empty cell beside a busy one is forecast 0: the city's drift is not lent to it."""
    t = np.arange(0.0, 10 * 3600.0, 3600.0)
    cells = np.r_[np.zeros(10, np.int64), np.ones(2, np.int64)]
    times = np.r_[t, [0.0, 3600.0]]
    values = np.r_[100.0 * np.arange(10), [0.0, 0.0]]
    shrink = SimpleGaussian(SimpleGaussianParams(pooling="shrink")).fit(times, cells, values)
    mean, _ = shrink.predict([1], 5 * 3600.0, 3600.0, 0.0)
    assert mean[0] == 0.0
    # The hard fallback lends the city-wide drift to the empty cell: every level has < 5
    # differences but the last, all ten (900 cars in 10 h), so 4 h give 360 cars.
    fallback = SimpleGaussian().fit(times, cells, values)
    mean_fb, _ = fallback.predict([1], 5 * 3600.0, 3600.0, 0.0)
    assert mean_fb[0] == pytest.approx(360.0)


def test_bins_follow_berlin_time_and_weekends() -> None:
    """Berlin is UTC+1 in winter, UTC+2 from 28 March 2021; 6 March 2021 is a Saturday."""
    p = SimpleGaussianParams(tz="Europe/Berlin", weekend=True)
    t = np.array(
        [
            _ts("2021-03-01T00:00:00"),  # Monday 01:00 local
            _ts("2021-04-01T00:00:00"),  # Thursday 02:00 local (summer time)
            _ts("2021-03-06T12:00:00"),  # Saturday 13:00 local
            _ts("2021-03-05T23:30:00"),  # Saturday 00:30 local (Friday in UTC)
            _ts("2021-03-07T23:30:00"),  # Monday 00:30 local (Sunday in UTC)
        ]
    )
    assert bin_of(t, p).tolist() == [1, 2, 24 + 13, 24 + 0, 0]


def test_time_in_bins_splits_friday_night_into_weekday_and_weekend() -> None:
    """Friday 22:00 to Saturday 02:00 (UTC): 2 h in weekday bins 22-23, 2 h in weekend 0-1."""
    t0 = np.array([_ts("2021-03-05T22:00:00")])
    t1 = np.array([_ts("2021-03-06T02:00:00")])
    tau = time_in_bins(t0, t1, 24, 0.0, weekend=True)
    expect = np.zeros((1, 48))
    expect[0, [22, 23, 24, 25]] = 3600.0
    np.testing.assert_array_equal(tau, expect)


def test_weekend_model_round_trips_and_keeps_both_kinds_of_day() -> None:
    """A weekend model has 2 x bins sums; its state rebuilds the same variances."""
    from skyquery.engine.forecast import model_from_state

    p = SimpleGaussianParams(bins_per_day=6, pooling="shrink", tz="Europe/Berlin", weekend=True)
    rng = np.random.default_rng(4)
    t = np.sort(rng.uniform(_ts("2021-03-01T00:00:00"), _ts("2021-03-15T00:00:00"), 300))
    c = rng.integers(0, 3, 300)
    m = SimpleGaussian(p).fit(t, c, rng.integers(0, 50, 300).astype(float))
    assert m.stats.shape == (3, 12, 6)
    back = model_from_state(m.state_dict())
    np.testing.assert_array_equal(back.bin_params([0, 1, 2])[1], m.bin_params([0, 1, 2])[1])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pooling": "median"}, r"pooling must be one of \['fallback', 'shrink'\], got 'median'"),
        ({"prior_n": 0.0}, "prior_n must be a finite number > 0, got 0.0"),
        ({"tz": "Mars/Olympus"}, "tz must be an IANA time zone like 'Europe/Berlin', got 'Mars"),
        ({"weekend": 1}, "weekend must be True or False, got 1"),
    ],
)
def test_new_params_are_checked(kwargs: dict[str, object], match: str) -> None:
    """Bad pooling, pseudo-count, time zone or weekend flag fail at construction."""
    with pytest.raises(ParamError, match=match):
        SimpleGaussianParams(**kwargs)  # type: ignore[arg-type]
