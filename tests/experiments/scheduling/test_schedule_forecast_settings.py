"""The scheduling program's forecast settings, per-band visit counts and fleet busyness."""

from __future__ import annotations

import numpy as np
import pytest

from skyquery.engine.forecast import SimpleGaussianParams
from skyquery.errors import ParamError
from skyquery.experiments.scheduling import (
    ExperimentParams,
    ScheduleParams,
    ScheduleProgram,
    SeriesTruth,
    SyntheticCityParams,
    synthetic_city,
)
from skyquery.experiments.scheduling.cities import forecast_params
from skyquery.experiments.scheduling.experiment import collect
from skyquery.experiments.scheduling.sim import SimResult
from skyquery.experiments.scheduling.truth import MARCH_2021_S
from skyquery.geo.grid import Grid

T0 = MARCH_2021_S


def _program(params: SimpleGaussianParams | None) -> ScheduleProgram:
    """Cell 0 gains 100 cars an hour for 9 h; cell 1 is seen empty twice."""
    grid = Grid((0.0, 0.0), 512.0, (1, 2))
    prog = ScheduleProgram(
        grid, T0, ttl=2, model="SimpleGaussian", horizon_s=3600.0, model_params=params
    )
    t = T0 + 3600.0 * np.arange(10)
    prog.deliver(np.zeros(10, np.int64), t, 100.0 * np.arange(10), np.r_[0.0, np.full(9, 100.0)])
    prog.deliver(np.ones(2, np.int64), t[:2], np.zeros(2), np.zeros(2))
    return prog


def test_model_params_reach_the_forecast() -> None:
    """Shrinkage forecasts the empty cell at 0 cars; the engine default lends it 720 (by hand)."""
    now = T0 + 9 * 3600.0
    shrink = _program(SimpleGaussianParams(pooling="shrink")).predicted("counts", now)
    assert shrink[1] == 0.0
    # Default fallback: cell 1 has 1 difference, so it borrows every cell's pooled drift,
    # 900 cars over 10 h of differences (90 an hour), for the 8 h since its last visit.
    default = _program(None).predicted("counts", now)
    assert default[1] == pytest.approx(720.0)


def test_forecast_params_follow_the_citys_time_zone() -> None:
    """The parking city's bins are Berlin time; the synthetic city's stay in UTC."""
    city = synthetic_city(SyntheticCityParams(n_side=2, days=0.1))
    assert forecast_params(city).tz is None
    parking = SeriesTruth(
        city.grid, (0.0, 0.0), city.cell_ids, city.capacity, city.times_s, city.occupancy,
        label="parking:germany_2021",
    )  # fmt: skip
    p = forecast_params(parking, pooling="fallback", bins_per_day=8)
    assert (p.tz, p.pooling, p.bins_per_day) == ("Europe/Berlin", "fallback", 8)


def test_collect_counts_visits_per_band_and_busy_time() -> None:
    """Hand case: 3 visits to band-0 cell 1, 1 to band-1 cell 2; 1 h flown of 2 x 3 h."""
    params = ExperimentParams(drones=(2,), policies=("TTLRates",), objectives=("counts",))
    sim = ScheduleParams(n_drones=2, duration_s=3 * 3600.0, warmup_s=0.0)
    r = SimResult(
        params=sim,
        flight_drone=np.array([0, 1]),
        flight_takeoff_s=np.array([0.0, 0.0]),
        flight_land_s=np.array([1800.0, 1800.0]),
        flight_duration_s=np.array([1800.0, 1800.0]),
        visit_flight=np.array([0, 0, 1, 1, 1]),
        visit_cell=np.array([1, 1, 1, 2, 7]),  # cell 7 has no parking
        visit_t_s=np.arange(5.0),
        visit_count=np.zeros(5),
        visit_new=np.zeros(5),
        eval_t_s=np.array([0.0]),
        errors={("latest", "counts"): np.array([1.0])},
    )
    out = collect(params, {"TTLRates/2": r}, "hand", np.array([1, 2, 3]), np.array([0, 1, 0]))
    f = out.flights["TTLRates/2"]
    assert f["visits_per_band"] == [1.5, 1.0]  # band 0: cells 1 and 3, 3 visits over 2 cells
    assert f["fly_fraction"] == pytest.approx(3600.0 / (2 * 3 * 3600.0))


def test_series_truth_checks_its_bands() -> None:
    """A band per parking cell, or an error saying how many were expected."""
    g = Grid((0.0, 0.0), 512.0, (1, 2))
    args = (g, (0.0, 0.0), np.array([0, 1]), np.ones(2), np.array([0.0]), np.ones((1, 2)))
    assert SeriesTruth(*args, band=np.array([1, 0])).band.tolist() == [1, 0]  # type: ignore[union-attr]
    with pytest.raises(ParamError, match=r"band must have one value per cell \(2\), got \(3,\)"):
        SeriesTruth(*args, band=np.array([0, 1, 2]))
