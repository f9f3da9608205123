"""MeanRevert and TwoState: hand-computed profiles, decay times and forecasts."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from skyquery.engine.forecast import MeanRevert, MeanRevertParams, TwoState, model_from_state
from skyquery.engine.forecast.revert import bin_weights, fit_revert
from skyquery.errors import ParamError

H = 3600.0


def _two_rows() -> MeanRevert:
    """One cell seen at 06:00 (10 cars) and 18:00 (30 cars) UTC; two bins, k = 1."""
    p = MeanRevertParams(bins_per_day=2, prior_n=1.0, decay_grid_h=(6.0, 12.0))
    return MeanRevert(p).fit([6 * H, 18 * H], [0, 0], [10.0, 30.0])


def test_profile_variance_and_decay_of_two_rows() -> None:
    """Shrunk profile 12.5 / 27.5, variance 6.25 and decay 6 h, as computed by hand."""
    # Cell mean 20; city shape r = ((0.5, 1.5) + 1) / 2 = (0.75, 1.25); profile
    # (10 + 20 * 0.75) / 2 = 12.5 and (30 + 20 * 1.25) / 2 = 27.5; deviations -2.5, +2.5;
    # q = 12.5 / 800; V = (12.5 + q * 400) / 3 = 6.25. The pair (dt 12 h) scores
    # (1 + e^-2)^2 = 1.289 for 6 h and (1 + e^-1)^2 = 1.871 for 12 h: 6 h wins.
    f = _two_rows().fitted()
    assert f is not None
    np.testing.assert_allclose(f.mu, [[12.5, 27.5]])
    np.testing.assert_allclose(f.var, [6.25])
    assert f.theta_s.tolist() == [6 * H] and f.city_theta_s == 6 * H


def test_forecast_between_the_two_rows() -> None:
    """At 12:00 from 06:00: mean 20 - 2.5 e^-1, variance 6.25 (1 - e^-2)."""
    mean, var = _two_rows().predict([0], [12 * H], [6 * H], [10.0])
    assert mean[0] == pytest.approx(20.0 - 2.5 * math.exp(-1.0))
    assert var[0] == pytest.approx(6.25 * (1.0 - math.exp(-2.0)))


def test_variance_saturates_and_mean_returns_to_the_profile() -> None:
    """Four days after the last row: the variance is V and the mean the profile's level."""
    mean, var = _two_rows().predict([0], [18 * H + 4 * 86400.0], [18 * H], [30.0])
    assert mean[0] == pytest.approx(27.5 + 2.5 * math.exp(-16.0))
    assert var[0] == pytest.approx(6.25, rel=1e-9)


def test_unknown_cell_keeps_its_last_value_with_the_prior_variance() -> None:
    """A cell without rows predicts its last value and prior_var."""
    mean, var = _two_rows().predict([7], [20 * H], [6 * H], [4.0])
    assert mean.tolist() == [4.0] and var.tolist() == [1.0]


def test_two_state_alternating_cell() -> None:
    """0, 1, 0, 1 hourly: P(1) = 0.5, decay 0.5 h; one hour after a 1, p = 0.5 + 0.5 e^-2."""
    grid = (0.5, 1.0, 2.0)
    m = TwoState(
        MeanRevertParams(bins_per_day=1, prior_n=1.0, decay_grid_h=grid, binary_var="bernoulli")
    )
    m.fit(np.arange(4) * H, np.zeros(4, np.int64), [0.0, 1.0, 0.0, 1.0])
    f = m.fitted()
    assert f is not None and f.theta_s.tolist() == [0.5 * H]
    np.testing.assert_allclose(f.mu, [[0.5]])
    mean, var = m.predict([0], [4 * H], [3 * H], [1.0])
    p = 0.5 + 0.5 * math.exp(-2.0)
    assert mean[0] == pytest.approx(p) and var[0] == pytest.approx(p * (1 - p))


def test_two_state_profile_follows_the_day() -> None:
    """Open by day, shut by night for a week: a day later the forecast is the daily pattern."""
    t = np.arange(0, 7 * 86400.0, 2 * H)
    hour = np.mod(t, 86400.0) / H
    v = ((hour >= 8) & (hour < 20)).astype(np.float64)
    p = MeanRevertParams(bins_per_day=12, interpolate=False, prior_n=1e-6, binary_var="bernoulli")
    m = TwoState(p)
    m.fit(t, np.zeros(len(t), np.int64), v)
    # The last row is at 22:00 (closed); 10 h later it is 08:00 (open), 24 h later 22:00.
    q_t = t[-1] + np.array([10.0, 24.0]) * H
    mean, var = m.predict([0, 0], q_t, t[-1], v[-1])
    assert mean[0] == pytest.approx(1.0, abs=1e-3) and mean[1] == pytest.approx(0.0, abs=1e-3)
    np.testing.assert_allclose(var, 0.0, atol=1e-3)


def test_two_batches_equal_one_fit_and_state_round_trips() -> None:
    """update() twice gives the same forecasts as one fit; JSON state rebuilds them."""
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0, 3 * 86400.0, 60))
    c = rng.integers(0, 3, 60)
    v = rng.integers(0, 40, 60).astype(np.float64)
    p = MeanRevertParams(tz="Europe/Berlin")
    once = MeanRevert(p).fit(t, c, v)
    inc = MeanRevert(p).update(t[:30], c[:30], v[:30]).update(t[30:], c[30:], v[30:])
    q = ([0, 1, 2], 4 * 86400.0, [t[-1]] * 3, [5.0, 6.0, 7.0])
    np.testing.assert_allclose(inc.predict(*q), once.predict(*q), rtol=1e-12)
    back = model_from_state(json.loads(json.dumps(once.state_dict())))
    assert isinstance(back, MeanRevert)
    np.testing.assert_allclose(back.predict(*q), once.predict(*q), rtol=1e-12)


def test_bin_weights_follow_local_time() -> None:
    """Berlin summer time: 04:00 UTC is 06:00 local, the centre of 4-hour bin 1."""
    t = np.array([1_625_097_600.0 + 4 * H])  # 2021-07-01 04:00 UTC
    lo, hi, w = bin_weights(t, MeanRevertParams(bins_per_day=6, tz="Europe/Berlin"))
    assert (lo.tolist(), hi.tolist(), w.tolist()) == ([1], [2], [0.0])
    lo, hi, w = bin_weights(t, MeanRevertParams(bins_per_day=6, interpolate=False))
    assert (lo.tolist(), hi.tolist(), w.tolist()) == ([1], [1], [0.0])


def test_constant_cell_takes_the_city_decay() -> None:
    """An always-empty cell has no variance and the city's decay; a changing one its own."""
    t = np.tile(np.arange(4) * H, 2)
    c = np.repeat([0, 1], 4)
    v = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0])
    f = fit_revert(t, c, v, MeanRevertParams(bins_per_day=1, decay_grid_h=(0.5, 1.0)), False)
    assert f.var[0] == 0.0 and f.theta_s[0] == f.city_theta_s == 0.5 * H
    assert f.theta_s[1] == 0.5 * H


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"bins_per_day": 7}, "bins_per_day must be a whole divisor of 86400, got 7"),
        ({"prior_n": 0.0}, "prior_n must be a finite number > 0, got 0.0"),
        ({"decay_grid_h": ()}, r"decay_grid_h must be finite hours > 0, got \(\)"),
        ({"decay_grid_h": (1.0, -2.0)}, r"decay_grid_h must be finite hours > 0"),
        ({"prior_var": -1.0}, "prior_var must be a finite number >= 0, got -1.0"),
        ({"interpolate": 1}, "interpolate must be True or False, got 1"),
        ({"binary_var": "beta"}, r"binary_var must be one of \['deviation', 'bernoulli'\]"),
        ({"tz": "Mars/Olympus"}, "tz must be an IANA time zone"),
    ],
)
def test_params_are_checked(kwargs: dict[str, object], match: str) -> None:
    """Each bad setting is a ParamError that names it."""
    with pytest.raises(ParamError, match=match):
        MeanRevertParams(**kwargs)  # type: ignore[arg-type]


def test_two_state_deviation_variance_of_an_unchanged_cell() -> None:
    """A cell always 1 beside one that flips: V = k q m^2 / (n + k) by hand, not 0."""
    t = np.tile(np.arange(4) * H, 2)
    c = np.repeat([0, 1], 4)
    v = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 1.0, 0.0, 1.0])
    p = MeanRevertParams(bins_per_day=1, prior_n=1.0, decay_grid_h=(1.0,))
    m = TwoState(p).fit(t, c, v)
    # City shape r = (4 + 4 + 1) / (8 + 1) = 1 (relative values 1,1,1,1 and 0,2,0,2);
    # profiles (4 + 1) / 5 = 1 and (2 + 0.5) / 5 = 0.5; deviations 0 and +-0.5, so
    # q = 1 / (4 * 1 + 4 * 0.25) = 0.2 and V_0 = (0 + 1 * 0.2 * 1) / (4 + 1) = 0.04.
    q = 0.2
    mean, var = m.predict([0], [4 * H], [3 * H], [1.0])
    assert mean[0] == pytest.approx(1.0)
    assert var[0] == pytest.approx(q / 5.0 * (1.0 - math.exp(-2.0)))
