"""The scheduling simulation on tiny synthetic cities with known truths."""

from __future__ import annotations

import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.experiments.scheduling import (
    ScheduleParams,
    ScheduleProgram,
    SeriesTruth,
    SyntheticCityParams,
    mean_abs_error,
    simulate,
    synthetic_city,
)
from skyquery.experiments.scheduling.truth import MARCH_2021_S
from skyquery.geo.grid import Grid

T0 = MARCH_2021_S


def _one_cell_city(value: float, span_s: float) -> SeriesTruth:
    grid = Grid((-256.0, -256.0), 512.0, (1, 1))
    return SeriesTruth(
        grid,
        (0.0, 0.0),
        np.array([0]),
        np.array([2 * value]),
        np.array([T0, T0 + span_s]),
        np.array([[value], [value]]),
    )


def test_mae_hand_case_one_cell() -> None:
    """One constant cell of 5 cars: only the score before the first landing is wrong."""
    city = _one_cell_city(5.0, 600.0)
    r = simulate(
        city,
        ScheduleParams(estimates=("latest",), eval_step_s=60.0, warmup_s=0.0, duration_s=600.0),
    )
    # Scored at 0, 60, ..., 600 s; the flight (dwell 42.95 s) lands before the 60 s score.
    assert r.eval_t_s.tolist() == [T0 + 60.0 * k for k in range(11)]
    assert len(r.flight_drone) == 1
    assert r.flight_duration_s[0] == pytest.approx((512 + 256) / (40 * 1609.344 / 3600))
    assert r.errors[("latest", "counts")].tolist() == [5.0] + [0.0] * 10
    assert r.mae("latest", "counts") == pytest.approx(5 / 11)
    assert r.mae("latest", "open") == pytest.approx(1 / 11)
    assert r.mae("latest", "total") == pytest.approx(5 / 11)


def test_mean_abs_error_rows() -> None:
    """The error of each time is the mean over cells of the absolute differences."""
    est = np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]])
    truth = np.array([[1.0, 0.0, 6.0], [1.0, -1.0, 1.0]])
    assert mean_abs_error(est, truth).tolist() == [5 / 3, 1.0]
    with pytest.raises(ParamError, match="one shape"):
        mean_abs_error(est, truth[:, :2])


def test_series_truth_values_and_arrivals() -> None:
    """Counts hold between samples; arrivals add the occupancy increases only."""
    grid = Grid((0.0, 0.0), 512.0, (1, 3))
    s = SeriesTruth(
        grid,
        (768.0, 256.0),
        np.array([0, 2]),
        np.array([10.0, 10.0]),
        np.array([0.0, 10.0, 20.0, 30.0]),
        np.array([[2.0, 1.0], [5.0, 1.0], [3.0, 0.0], [6.0, 4.0]]),
    )
    assert s.value([0, 1, 2], 15.0).tolist() == [5.0, 0.0, 1.0]
    assert s.value([0], -5.0).tolist() == [2.0]
    assert s.new_cars([0, 2], 0.0, 30.0).tolist() == [6.0, 4.0]
    assert s.new_cars([0], 10.0, 25.0).tolist() == [0.0]


def test_ttl_visits_parking_cells_every_flight_and_retires_empty_ones() -> None:
    """TTLRates(ttl=2): empty cells get exactly 2 visits; parking cells one every flight."""
    city = synthetic_city(SyntheticCityParams(n_side=4, days=0.5, seed=3))
    r = simulate(
        city,
        ScheduleParams(rates="TTLRates", ttl=2, duration_s=0.5 * 86400, warmup_s=0.0),
    )
    visits = np.bincount(r.visit_cell, minlength=16)
    parking = np.isin(np.arange(16), city.cell_ids)
    assert (city.value(city.cell_ids, r.visit_t_s.min()) > 0).all()
    assert visits[~parking].tolist() == [2] * int((~parking).sum())
    n_flights = len(r.flight_drone)
    assert n_flights >= 4
    assert visits[parking].tolist() == [n_flights] * int(parking.sum())
    # Each parking cell is seen again within one flight plus one recharge.
    for c in city.cell_ids:
        gaps = np.diff(np.sort(r.visit_t_s[r.visit_cell == c]))
        assert gaps.max() <= 3600.0 + 1800.0


def test_perfectly_predictable_cell_gets_zero_forecast_priority() -> None:
    """A constant cell gets only the 1e-3 floor; a cell alternating 0, 2 gets 9.6 (by hand)."""
    grid = Grid((0.0, 0.0), 512.0, (1, 3))
    prog = ScheduleProgram(
        grid, T0, ttl=2, model="SimpleGaussian", horizon_s=3600.0, rate_power=1.0
    )
    t = T0 + 3600.0 * np.arange(7)
    prog.deliver(np.zeros(7, np.int64), t, np.full(7, 10.0), np.zeros(7))
    prog.deliver(np.ones(7, np.int64), t, np.array([0, 2, 0, 2, 0, 2, 0.0]), np.zeros(7))
    now = T0 + 7 * 3600.0
    prio = prog.priorities("ForecastRates", now, "counts")
    # Cell 1: 6 differences of +-2 over 1 h each, pooled over the day: drift 0, variance
    # 24 / (21600 - 3600) per s. At 1 h after the last visit with a 1 h horizon the rate is
    # that times 7200 s = 9.6, accumulated for 1 h: 9.6. Cell 2 (never seen) takes the
    # largest rate, 9.6, accumulated since the start (7 h). Cell 0's variance is 0, so it
    # gets the floor, 1e-3 of the largest rate.
    assert prio[0] == pytest.approx(9.6e-3)
    assert prio[1] == pytest.approx(9.6)
    assert prio[2] == pytest.approx(9.6 * 7)
    ttl = prog.priorities("TTLRates", now)
    assert ttl.tolist() == pytest.approx([1.0, 1.0, 7.0])


def test_forecast_rate_is_cube_root_of_variance_per_hour() -> None:
    """With rate_power 1/3 the alternating cell's rate is (9.6 / 2 h) ** (1/3) (by hand)."""
    grid = Grid((0.0, 0.0), 512.0, (1, 3))
    prog = ScheduleProgram(grid, T0, ttl=2, model="SimpleGaussian", horizon_s=3600.0)
    t = T0 + 3600.0 * np.arange(7)
    prog.deliver(np.zeros(7, np.int64), t, np.full(7, 10.0), np.zeros(7))
    prog.deliver(np.ones(7, np.int64), t, np.array([0, 2, 0, 2, 0, 2, 0.0]), np.zeros(7))
    now = T0 + 7 * 3600.0
    prio = prog.priorities("ForecastRates", now, "counts")
    # Cell 1: variance 9.6 at 1 h after the visit plus the 1 h horizon, i.e. 4.8 per hour;
    # 4.8 ** (1/3) = 1.68687..., accumulated for 1 h. Cell 2 (never seen) takes that
    # largest rate for 7 h; cell 0 (variance 0) gets the 1e-3 floor of it.
    r = 4.8 ** (1.0 / 3.0)
    assert prio[1] == pytest.approx(r)
    assert prio[2] == pytest.approx(7 * r)
    assert prio[0] == pytest.approx(1e-3 * r)


@pytest.mark.parametrize(
    ("power", "match"),
    [(0.0, "rate_power must be a number in"), (1.5, "rate_power must be a number in")],
)
def test_rate_power_out_of_range_is_refused(power: float, match: str) -> None:
    """A rate power outside (0, 1] is refused by ScheduleParams and ScheduleProgram."""
    grid = Grid((0.0, 0.0), 512.0, (1, 3))
    with pytest.raises(ParamError, match=match):
        ScheduleParams(rate_power=power)
    with pytest.raises(ParamError, match=match):
        ScheduleProgram(grid, T0, ttl=2, model="SimpleGaussian", horizon_s=3600.0, rate_power=power)


def test_more_drones_give_lower_error() -> None:
    """Three drones track a city that one drone cannot cover better on every objective."""
    city = synthetic_city(SyntheticCityParams(n_side=8, days=0.5, seed=1))
    base = ScheduleParams(
        rates="TTLRates",
        battery_s=900.0,
        recharge_s=900.0,
        duration_s=0.5 * 86400,
        warmup_s=0.1 * 86400,
        estimates=("latest",),
    )
    one = simulate(city, base)
    three = simulate(city, ScheduleParams(**{**base.__dict__, "n_drones": 3}))
    for obj in ("counts", "open", "total"):
        assert three.mae("latest", obj) < 0.8 * one.mae("latest", obj)


def test_rerouting_respects_battery_and_claims() -> None:
    """Every flight fits its battery, and flights in the air never share a cell."""
    city = synthetic_city(SyntheticCityParams(n_side=8, days=0.25, seed=2))
    r = simulate(
        city,
        ScheduleParams(
            n_drones=3,
            rates="ForecastRates",
            estimates=("forecast",),
            objectives=("counts",),
            battery_s=1200.0,
            recharge_s=600.0,
            duration_s=0.25 * 86400,
            warmup_s=0.0,
        ),
    )
    assert len(r.flight_drone) >= 20
    assert (r.flight_duration_s <= 1200.0 * (1 + 1e-9)).all()
    assert np.allclose(r.flight_land_s - r.flight_takeoff_s, r.flight_duration_s)
    take, land = r.flight_takeoff_s[r.visit_flight], r.flight_land_s[r.visit_flight]
    assert ((r.visit_t_s > take) & (r.visit_t_s < land)).all()
    for a in range(len(r.flight_drone)):
        for b in range(a + 1, len(r.flight_drone)):
            overlap = r.flight_takeoff_s[b] < r.flight_land_s[a] and (
                r.flight_takeoff_s[a] < r.flight_land_s[b]
            )
            if overlap:
                ca = set(r.visit_cell[r.visit_flight == a].tolist())
                cb = set(r.visit_cell[r.visit_flight == b].tolist())
                assert not ca & cb
    # A drone's next flight starts after its landing plus the recharge.
    for d in range(3):
        mine = np.flatnonzero(r.flight_drone == d)
        assert (r.flight_takeoff_s[mine[1:]] >= r.flight_land_s[mine[:-1]] + 600.0 - 1e-6).all()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_drones": 0}, "n_drones must be an integer >= 1, got 0"),
        ({"rates": "Random"}, "rates must be one of"),
        ({"objective": "speed"}, "objective must be one of"),
        ({"estimates": ("guess",)}, "estimates must be among"),
        ({"battery_s": 0.0}, "battery_s must be a finite number > 0"),
        ({"recharge_s": -1.0}, "recharge_s must be a finite number >= 0"),
        ({"ttl": 0}, "ttl must be an integer >= 1"),
        ({"solver": "gurobi"}, "solver must be one of"),
        ({"seed": -1}, "seed must be a non-negative integer, got -1"),
        ({"seed": True}, "seed must be a non-negative integer, got True"),
        ({"time_limit_s": float("inf")}, "time_limit_s must be a finite number"),
        ({"route_iterations": 0}, "route_iterations must be an integer >= 1 or None, got 0"),
        (
            {"solver": "ortools"},
            "route_iterations applies to the pyvrp solver only, got solver 'ortools'",
        ),
    ],
)
def test_schedule_params_errors(kwargs: dict[str, object], match: str) -> None:
    """Bad simulation parameters fail with a message naming the parameter."""
    with pytest.raises(ParamError, match=match):
        ScheduleParams(**kwargs)  # type: ignore[arg-type]


def test_dwell_is_the_extra_sweep_of_a_cell() -> None:
    """A 512 m cell seen by a 256 m camera costs one more lane plus a lane change."""
    p = ScheduleParams()
    assert p.dwell_s(512.0) == pytest.approx(768.0 / p.speed_mps)
    assert p.dwell_s(256.0) == 0.0


def test_iteration_budget_makes_a_run_reproducible() -> None:
    """Two runs with the routing's iteration budget fly the same flights and score the same."""
    city = synthetic_city(SyntheticCityParams(n_side=6, days=0.25, seed=4))
    params = ScheduleParams(
        n_drones=2,
        rates="ForecastRates",
        estimates=("forecast",),
        objectives=("counts",),
        duration_s=0.25 * 86400,
        warmup_s=0.0,
        route_iterations=60,
        time_limit_s=30.0,
    )
    a, b = simulate(city, params), simulate(city, params)
    assert len(a.visit_cell) > 50
    assert a.visit_cell.tolist() == b.visit_cell.tolist()
    assert a.visit_t_s.tolist() == b.visit_t_s.tolist()
    assert a.mae("forecast", "counts") == b.mae("forecast", "counts")
