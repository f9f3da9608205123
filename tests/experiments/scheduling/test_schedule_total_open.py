"""The schedule program's censoring-aware total (Arrivals) and open forecast from the counts."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.special import ndtr

from skyquery.engine.forecast import ArrivalsParams, MeanRevertParams
from skyquery.engine.ops.rates import ForecastRates, ForecastRatesParams
from skyquery.errors import ParamError
from skyquery.experiments.scheduling import ScheduleProgram
from skyquery.experiments.scheduling.program import ARRIVALS, ForecastSetting
from skyquery.experiments.scheduling.truth import MARCH_2021_S
from skyquery.geo.grid import Grid

T0 = MARCH_2021_S
H = 3600.0
#: One daily bin and no shrinkage, so that the rates are what the gaps say.
RAW = ArrivalsParams(bins_per_day=1, prior_h=1e-9, scale_prior_h=1e-9)


def _program(per_objective: dict[str, ForecastSetting]) -> ScheduleProgram:
    grid = Grid((0.0, 0.0), 512.0, (1, 3))
    return ScheduleProgram(
        grid, T0, ttl=2, model="SimpleGaussian", horizon_s=H, per_objective=per_objective
    )


def test_total_adds_the_arrivals_a_turned_over_lot_hid() -> None:
    """30 cars, 20 new in 4 h, then 5 of 5 new: the total is 70, not the plain sum 55.

    With one bin and no shrinkage the rate is (20 + A) per 8 h, and A = E[A | A >= 5] under
    Poisson((20 + A)/2), whose fixed point is 20; an hour later 40/8 = 5 more are expected.
    """
    prog = _program({"total": ForecastSetting(ARRIVALS, RAW)})
    t = T0 + H * np.array([0.0, 4.0, 8.0])
    prog.deliver(np.zeros(3, np.int64), t, np.array([30.0, 30.0, 5.0]), np.array([30.0, 20, 5]))
    assert prog.outputs().latest("total")[0] == 55.0
    assert prog.predicted("total", T0 + 8 * H)[0] == pytest.approx(70.0, abs=0.01)
    assert prog.predicted("total", T0 + 9 * H)[0] == pytest.approx(75.0, abs=0.01)
    assert prog.predicted("total", T0 + 9 * H)[1:].tolist() == [0.0, 0.0]  # never seen


def test_total_routes_by_its_route_model_over_the_running_total() -> None:
    """With a route model the rates are SimpleGaussian's on the running total, not Arrivals'."""
    sg_only = _program({"total": ForecastSetting("SimpleGaussian", None, 1.0)})
    both = _program({"total": ForecastSetting(ARRIVALS, RAW, 1.0, route_model="SimpleGaussian")})
    t = T0 + H * np.arange(5)
    for prog in (sg_only, both):
        prog.deliver(np.zeros(5, np.int64), t, np.full(5, 9.0), np.array([9.0, 1, 3, 0, 2]))
    now = T0 + 5 * H
    assert both.priorities("ForecastRates", now, "total").tolist() == pytest.approx(
        sg_only.priorities("ForecastRates", now, "total").tolist()
    )
    # ... while the forecast is Arrivals': 15 seen, plus 1 h at 6 per 4 h.
    assert both.predicted("total", now)[0] == pytest.approx(16.5)


def test_open_from_counts_thresholds_the_counts_forecast() -> None:
    """open = MeanRevert(counts) > capacity/2; the rate is P(wrong) = min(p, 1 - p)."""
    mr = MeanRevertParams(bins_per_day=1, prior_n=1e-9, decay_grid_h=(1.0,))
    setting = ForecastSetting("MeanRevert", mr, 1.0, "level", source="counts")
    prog = _program({"open": setting})
    t = T0 + H * np.arange(7)
    prog.deliver(np.zeros(7, np.int64), t, np.full(7, 10.0), np.zeros(7))
    prog.deliver(np.ones(7, np.int64), t, np.array([0, 2, 0, 2, 0, 2, 0.0]), np.zeros(7))
    now = T0 + 7 * H
    # Cell 1 (capacity 2): the forecast (6/7)(1 - e^-1) = 0.54 is below 1: closed.
    # Cell 0 (capacity 10) holds 10 > 5: open. Cell 2 is never seen.
    assert prog.predicted("open", now).tolist() == [1.0, 0.0, 0.0]
    rates, _ = prog.forecast("open", now)
    var, mean = ForecastRates(ForecastRatesParams("MeanRevert", horizon_s=H), mr).run(
        prog.context(now), prog.outputs().counts
    )
    assert mean.value[1] == pytest.approx(6.0 / 7.0 * (1.0 - math.exp(-1.0)))
    p = ndtr((mean.value - np.array([5.0, 1.0])) / np.sqrt(np.maximum(var.value, 1e-12)))
    assert rates.value.tolist() == pytest.approx(np.minimum(p, 1 - p).tolist())
    assert rates.value[0] < 1e-6 < rates.value[1] < 0.5


@pytest.mark.parametrize(
    ("per_objective", "match"),
    [
        ({"counts": ForecastSetting(ARRIVALS)}, "estimates the total only, got it for 'counts'"),
        (
            {"total": ForecastSetting("MeanRevert", source="counts")},
            "forecasts open only, got it for 'total'",
        ),
    ],
)
def test_settings_for_the_wrong_objective_are_refused(
    per_objective: dict[str, ForecastSetting], match: str
) -> None:
    """Arrivals outside the total, or source='counts' outside open, is a one-line error."""
    with pytest.raises(ParamError, match=match):
        _program(per_objective)


def test_arrivals_refuses_other_params() -> None:
    """The total's Arrivals model needs ArrivalsParams, not another model's."""
    prog = _program({"total": ForecastSetting(ARRIVALS, MeanRevertParams())})
    prog.deliver(np.zeros(1, np.int64), np.array([T0]), np.array([3.0]), np.array([3.0]))
    with pytest.raises(ParamError, match="expected ArrivalsParams for the total"):
        prog.predicted("total", T0 + H)


def test_total_counts_from_total_start_s() -> None:
    """total_start_s 4 h before the first visit adds E[A | A >= 10] at the measured 5 cars/h
    (without the cars parked at the start, ``start_cars``: tests/engine)."""
    from scipy.stats import poisson

    grid = Grid((0.0, 0.0), 512.0, (1, 3))
    prog = ScheduleProgram(
        grid, T0, ttl=2, model="SimpleGaussian", horizon_s=H, total_start_s=T0 - 4 * H,
        per_objective={"total": ForecastSetting(ARRIVALS, replace(RAW, start_cars=False))},
    )  # fmt: skip
    prog.deliver(np.zeros(2, np.int64), T0 + H * np.array([0.0, 4.0]), np.array([10.0, 30]),
                 np.array([10.0, 20]))  # fmt: skip
    first = 20.0 * poisson.sf(8, 20.0) / poisson.sf(9, 20.0)
    assert prog.predicted("total", T0 + 4 * H)[0] == pytest.approx(first + 20.0)


def test_open_reports_the_counts_but_routes_by_its_route_model() -> None:
    """source='counts' with a route model: TwoState's rates, the thresholded counts' forecast."""
    mr = MeanRevertParams(bins_per_day=1, prior_n=1e-9, decay_grid_h=(1.0,))
    two_state = _program({"open": ForecastSetting("TwoState", mr, 1.0)})
    both = _program(
        {
            "open": ForecastSetting(
                "MeanRevert", mr, 1.0, route_model="TwoState", route_params=mr, source="counts"
            )
        }
    )
    t = T0 + H * np.arange(7)
    for prog in (two_state, both):
        prog.deliver(np.zeros(7, np.int64), t, np.array([9, 1, 9, 1, 9, 1, 9.0]), np.zeros(7))
        prog.deliver(np.ones(7, np.int64), t, np.array([0, 2, 0, 2, 0, 2, 0.0]), np.zeros(7))
    now = T0 + 7 * H
    assert both.priorities("ForecastRates", now, "open").tolist() == pytest.approx(
        two_state.priorities("ForecastRates", now, "open").tolist()
    )
    # The report is the counts' forecast against half the capacity: cell 0's
    # 5 + (9 - 5) e^-1 = 6.47 > 4.5 and cell 1's (6/7)(1 - e^-1) = 0.54 < 1.
    assert both.predicted("open", now).tolist() == [1.0, 0.0, 0.0]


def test_open_explores_a_cell_where_no_car_was_seen() -> None:
    """A cell seen only empty has no capacity yet: open gives it the rate of a cell never
    visited (the largest) instead of its forecast's (0: an empty cell is never open), until
    TTL retires it."""
    grid = Grid((0.0, 0.0), 512.0, (1, 3))
    mr = MeanRevertParams(bins_per_day=1, prior_n=1e-9, decay_grid_h=(1.0,))
    prog = ScheduleProgram(
        grid,
        T0,
        ttl=2,
        retire_span_s=12 * H,
        model="SimpleGaussian",
        horizon_s=H,
        per_objective={"open": ForecastSetting("TwoState", mr, 1.0)},
    )
    t = T0 + H * np.arange(6)
    prog.deliver(np.zeros(6, np.int64), t, np.array([9, 1, 9, 1, 9, 1.0]), np.zeros(6))
    prog.deliver(np.array([1]), T0 + np.array([H]), np.zeros(1), np.zeros(1))
    now = T0 + 6 * H
    var, _ = prog.forecast("open", now)
    assert var.to_dense(fill=np.nan).reshape(-1)[1] == 0.0
    rates = prog.rates("ForecastRates", now, "open").to_dense(fill=0.0).reshape(-1)
    assert rates[0] > 0 and rates[1] == rates[2] == rates.max()
    # Empty again 12 h later: TTL retires it, and open does not bring it back.
    prog.deliver(np.array([1]), T0 + np.array([13 * H]), np.zeros(1), np.zeros(1))
    later = prog.rates("ForecastRates", T0 + 14 * H, "open").to_dense(fill=0.0).reshape(-1)
    assert later[1] == 0.0 and later[2] == later.max() > 0
