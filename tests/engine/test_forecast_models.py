"""GP and ARIMA: variance grows with the time since the last observation; state persists."""

from __future__ import annotations

import json

import numpy as np
import pytest

from skyquery.engine.forecast import ARIMA, GP, ForecastModel, model_class, model_from_state
from skyquery.errors import ParamError


def _walk(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A random walk with unit steps observed every 15 min."""
    rng = np.random.default_rng(seed)
    return np.arange(n) * 900.0, np.cumsum(rng.normal(0, 1, n))


@pytest.mark.parametrize("cls", [GP, ARIMA])
def test_variance_grows_with_time_since_last_observation(cls: type[ForecastModel]) -> None:
    """1, 4 and 16 steps ahead: the variance increases, near a random walk's 1, 4, 16."""
    t, v = _walk(120, seed=4)
    m = cls().fit(t, np.zeros(len(t), np.int64), v)
    h = np.array([1, 4, 16])
    _, var = m.predict(np.zeros(3, np.int64), t[-1] + h * 900.0, t[-1], v[-1])
    assert np.all(np.diff(var) > 0)
    np.testing.assert_allclose(var / h, 1.0, rtol=0.5)


@pytest.mark.parametrize("cls", [GP, ARIMA])
def test_constant_cell_has_no_variance(cls: type[ForecastModel]) -> None:
    """A cell that steps by exactly +1 predicts +1 per step with zero variance."""
    t = np.arange(30) * 900.0
    m = cls().fit(t, np.zeros(30, np.int64), np.arange(30.0))
    mean, var = m.predict([0], t[-1] + 1800.0, t[-1], 29.0)
    assert mean[0] == pytest.approx(31.0, abs=1e-6)
    assert var[0] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("cls", [GP, ARIMA])
def test_state_round_trip_and_incremental_update(cls: type[ForecastModel]) -> None:
    """JSON state rebuilds the same predictions; two batches match one fit closely."""
    t, v = _walk(80, seed=6)
    c = np.zeros(80, np.int64)
    once = cls().fit(t, c, v)
    q = (np.zeros(2, np.int64), t[-1] + np.array([900.0, 3600.0]), t[-1], v[-1])
    back = model_from_state(json.loads(json.dumps(once.state_dict())))
    np.testing.assert_allclose(back.predict(*q), once.predict(*q), rtol=1e-9)
    inc = cls().update(t[:50], c[:50], v[:50]).update(t[50:], c[50:], v[50:])
    np.testing.assert_allclose(inc.predict(*q)[0], once.predict(*q)[0], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(inc.predict(*q)[1], once.predict(*q)[1], rtol=0.05)


def test_model_names_are_case_insensitive() -> None:
    """SimpleGaussian / gp / Arima resolve; an unknown name is a ParamError."""
    assert model_class("gp") is GP and model_class("Arima") is ARIMA
    with pytest.raises(
        ParamError, match="one of SimpleGaussian, GP, ARIMA, MeanRevert, TwoState; got 'Prophet'"
    ):
        model_class("Prophet")
