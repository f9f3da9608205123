"""Per-objective ForecastRates settings: model, rate power and the "level" prize."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skyquery.engine.forecast import MeanRevertParams
from skyquery.errors import ParamError
from skyquery.experiments.scheduling import (
    ScheduleParams,
    ScheduleProgram,
    SeriesTruth,
    SyntheticCityParams,
    synthetic_city,
)
from skyquery.experiments.scheduling.cities import forecast_settings
from skyquery.experiments.scheduling.program import ForecastSetting
from skyquery.experiments.scheduling.truth import MARCH_2021_S
from skyquery.geo.grid import Grid

T0 = MARCH_2021_S


def _program(**kwargs: object) -> ScheduleProgram:
    """Cell 0 holds 10 cars for 7 h, cell 1 alternates 0, 2 hourly, cell 2 is never seen."""
    grid = Grid((0.0, 0.0), 512.0, (1, 3))
    prog = ScheduleProgram(
        grid,
        T0,
        ttl=2,
        model="SimpleGaussian",
        horizon_s=3600.0,
        **kwargs,  # type: ignore[arg-type]
    )
    t = T0 + 3600.0 * np.arange(7)
    prog.deliver(np.zeros(7, np.int64), t, np.full(7, 10.0), np.zeros(7))
    prog.deliver(np.ones(7, np.int64), t, np.array([0, 2, 0, 2, 0, 2, 0.0]), np.zeros(7))
    return prog


def test_level_prize_is_the_variance_to_the_power() -> None:
    """prize="level", power 1/2: the rate is sqrt(9.6) / 2 h, its priority after 1 h half that."""
    setting = ForecastSetting("SimpleGaussian", None, 0.5, "level")
    prio = _program(per_objective={"counts": setting}).priorities(
        "ForecastRates", T0 + 7 * 3600.0, "counts"
    )
    # Cell 1's variance at 1 h after its visit plus the 1 h horizon is 9.6 (see
    # test_schedule_sim); the rate is 9.6 ** 0.5 over the 2 h span, accumulated for 1 h.
    r = math.sqrt(9.6) / 2.0
    assert prio[1] == pytest.approx(r)
    assert prio[2] == pytest.approx(7 * r)
    assert prio[0] == pytest.approx(1e-3 * r)


def test_per_objective_model_reaches_that_objective_only() -> None:
    """counts by MeanRevert: (6/7)(1 - e^-1) for the alternating cell; open keeps the default."""
    mr = MeanRevertParams(bins_per_day=1, prior_n=1e-9, decay_grid_h=(1.0,))
    prog = _program(per_objective={"counts": ForecastSetting("MeanRevert", mr)})
    assert prog.settings["counts"].model == "MeanRevert"
    assert prog.settings["open"] == ForecastSetting("SimpleGaussian", None, 1.0 / 3.0)
    pred = prog.predicted("counts", T0 + 7 * 3600.0)
    # Profile: the cell's mean 6/7 (one bin, no shrinkage); the last value 0, 1 h ago,
    # relaxes toward it with a 1 h decay time. Cell 0 stays at 10.
    assert pred[1] == pytest.approx(6.0 / 7.0 * (1.0 - math.exp(-1.0)))
    assert pred[0] == pytest.approx(10.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"rate_power": 0.0}, "rate_power must be a number in"),
        ({"prize": "area"}, r"prize must be one of \['rate', 'level', 'excess'\], got 'area'"),
        ({"source": "open"}, r"source must be one of \['counts'\] or None, got 'open'"),
        ({"model": "Prophet"}, "model must be one of"),
        ({"route_model": "Prophet"}, "model must be one of"),
    ],
)
def test_forecast_setting_is_checked(kwargs: dict[str, object], match: str) -> None:
    """A bad power, prize or model name is a ParamError that names it."""
    with pytest.raises(ParamError, match=match):
        ForecastSetting(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("per_objective", "match"),
    [
        ((("speed", ForecastSetting()),), "per_objective must hold"),
        ((("counts", "MeanRevert"),), "per_objective must hold"),
    ],
)
def test_schedule_params_check_per_objective(per_objective: object, match: str) -> None:
    """ScheduleParams refuses per_objective entries that are not (objective, setting)."""
    with pytest.raises(ParamError, match=match):
        ScheduleParams(per_objective=per_objective)  # type: ignore[arg-type]


def test_program_refuses_unknown_objective() -> None:
    """ScheduleProgram refuses a per_objective key that is not an objective."""
    with pytest.raises(ParamError, match=r"per_objective keys must be among"):
        _program(per_objective={"cars": ForecastSetting()})


def test_forecast_settings_per_objective() -> None:
    """The tuned defaults: MeanRevert routed by SimpleGaussian; open from the counts'
    MeanRevert in 3-hour bins, routed by TwoState; Arrivals routed by SimpleGaussian."""
    city = synthetic_city(SyntheticCityParams(n_side=2, days=0.1))
    parking = SeriesTruth(
        city.grid, (0.0, 0.0), city.cell_ids, city.capacity, city.times_s, city.occupancy,
        label="parking:germany_2021",
    )  # fmt: skip
    got = dict(forecast_settings(parking))
    assert [(o, s.model, s.route_model, s.rate_power, s.source) for o, s in got.items()] == [
        ("counts", "MeanRevert", "SimpleGaussian", 0.75, None),
        ("open", "MeanRevert", "TwoState", 1.0 / 3.0, "counts"),
        ("total", "Arrivals", "SimpleGaussian", 1.0 / 3.0, None),
    ]
    assert got["open"].model_params.bins_per_day == 8  # type: ignore[union-attr]
    assert got["open"].route_params.bins_per_day == 6  # type: ignore[union-attr]
    for s in got.values():
        assert getattr(s.model_params, "tz", None) == "Europe/Berlin"
    assert dict(forecast_settings(city))["open"].model_params.tz is None  # type: ignore[union-attr]
    ScheduleParams(per_objective=forecast_settings(parking))  # accepted as it is


def test_route_model_gives_the_rates_and_model_the_forecast() -> None:
    """MeanRevert reports (6/7)(1 - e^-1) while SimpleGaussian's 9.6 routes (by hand)."""
    mr = MeanRevertParams(bins_per_day=1, prior_n=1e-9, decay_grid_h=(1.0,))
    setting = ForecastSetting("MeanRevert", mr, 1.0, route_model="SimpleGaussian")
    prog = _program(per_objective={"counts": setting})
    now = T0 + 7 * 3600.0
    prio = prog.priorities("ForecastRates", now, "counts")
    # As in test_schedule_sim: SimpleGaussian's variance 9.6 for the alternating cell,
    # 7 h of the largest rate for the unseen cell, the 1e-3 floor for the constant one.
    assert prio.tolist() == pytest.approx([9.6e-3, 9.6, 9.6 * 7])
    assert prog.predicted("counts", now)[1] == pytest.approx(6.0 / 7.0 * (1.0 - math.exp(-1.0)))


@pytest.mark.parametrize(("span_s", "expected"), [(0.0, 0.0), (43200.0, 168.0)])
def test_retire_span_keeps_a_cell_seen_empty_within_one_night(
    span_s: float, expected: float
) -> None:
    """Two empty visits 1 h apart: retired by TTL, kept (rate 28, 6 h: 168) with a 12 h span."""
    grid = Grid((0.0, 0.0), 512.0, (1, 2))
    prog = ScheduleProgram(
        grid, T0, ttl=2, model="SimpleGaussian", horizon_s=3600.0, rate_power=1.0,
        retire_span_s=span_s,
    )  # fmt: skip
    t = T0 + 3600.0 * np.arange(7)
    prog.deliver(np.zeros(7, np.int64), t, np.array([0, 2, 0, 2, 0, 2, 0.0]), np.zeros(7))
    prog.deliver(np.ones(2, np.int64), t[:2], np.zeros(2), np.zeros(2))
    prio = prog.priorities("ForecastRates", T0 + 7 * 3600.0, "counts")
    # Cell 1 has one difference, so (engine default, fallback) it takes the variance of all
    # 7 differences: RSS 24 over 7 h - 7 h^2 / 7 h = 6 h, i.e. 24 / 21600 per s; 6 h after
    # its visit plus the 1 h horizon that is 28, accumulated for 6 h: 168. Cell 0 keeps
    # its own 9.6 (see test_schedule_sim).
    assert prio[1] == pytest.approx(expected)
    assert prio[0] == pytest.approx(9.6)


def test_retire_span_is_checked() -> None:
    """A negative retire span is refused by ScheduleParams and ScheduleProgram."""
    with pytest.raises(ParamError, match=r"retire_span_s must be a number >= 0, got -1\.0"):
        ScheduleParams(retire_span_s=-1.0)
    with pytest.raises(ParamError, match=r"retire_span_s must be a number >= 0, got -1\.0"):
        _program(retire_span_s=-1.0)
