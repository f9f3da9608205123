"""Tests for the drone: exact waypoint kinematics, the speed limit and sensor statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.geo.crs import Region
from skyquery.sim.drone import DroneParams, Route, Trajectory, simulate_telemetry

REGION = Region("t", -83.0, 40.0)


def test_true_track_reaches_every_waypoint_and_respects_the_speed_limit() -> None:
    """The drone stops exactly on each waypoint and never flies faster than 10 m/s."""
    route = Route(np.array([[0, 0], [200, 0], [200, 40], [0, 40], [0, 80]], dtype=float))
    tr = Trajectory(route, DroneParams(speed_mps=10.0, accel_mps2=2.0))
    ends = np.array([s.t1 for s in tr._segs if s.v_peak > 0])
    st = tr.sample(ends)
    np.testing.assert_allclose(np.column_stack([st.x_m, st.y_m]), route.waypoints_m[1:], atol=1e-9)
    t = np.arange(0.0, tr.duration_s, 0.01)
    s = tr.sample(t)
    step = np.hypot(np.diff(s.x_m), np.diff(s.y_m)) / 0.01
    assert float(step.max()) <= 10.0 + 1e-6
    assert float(s.speed_mps.max()) == pytest.approx(10.0)
    assert float(np.abs(s.h_m - 60.0).max()) == 0.0


def test_short_leg_has_a_triangular_profile() -> None:
    """A 10 m leg at 2 m/s2 peaks at sqrt(20) m/s and takes 2 sqrt(5) s."""
    tr = Trajectory(Route(np.array([[0.0, 0.0], [10.0, 0.0]])), DroneParams())
    assert tr.duration_s == pytest.approx(2 * math.sqrt(5.0))
    assert float(tr.sample(tr.duration_s / 2).speed_mps[0]) == pytest.approx(math.sqrt(20.0))


def test_turns_happen_on_the_spot_at_the_yaw_rate() -> None:
    """A 90 degree turn at 60 deg/s takes 1.5 s, during which the drone does not move."""
    tr = Trajectory(Route(np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]])), DroneParams())
    turn = next(s for s in tr._segs if s.v_peak == 0.0)
    assert turn.t1 - turn.t0 == pytest.approx(1.5)
    mid = tr.sample((turn.t0 + turn.t1) / 2)
    assert (float(mid.x_m[0]), float(mid.y_m[0])) == (20.0, 0.0)
    assert float(mid.yaw_rad[0]) == pytest.approx(math.pi / 4)


def test_gps_and_compass_errors_match_their_configured_statistics() -> None:
    """Over 20 one-hour hovers, GPS error std is about 1.53 m and the compass bias 2.5 deg."""
    p = DroneParams()
    ex, ey, eyaw = [], [], []
    for seed in range(20):
        tr = Trajectory(Route(np.array([[0.0, 0.0], [0.001, 0.0]])), p)
        tel, truth = simulate_telemetry(tr, REGION, 3600.0, 0.0, seed)
        x, y = REGION.to_local(tel.lon, tel.lat)
        ex.append(x - truth.x_m)
        ey.append(y - truth.y_m)
        d = (tel.yaw_deg - (90.0 - np.degrees(truth.yaw_rad))) % 360.0
        eyaw.append(np.where(d > 180, d - 360, d))
    expected = math.hypot(p.gps_bias_m, p.gps_noise_m)
    assert float(np.std(np.concatenate(ex))) == pytest.approx(expected, rel=0.15)
    assert float(np.std(np.concatenate(ey))) == pytest.approx(expected, rel=0.15)
    biases = np.array([e.mean() for e in eyaw])
    np.testing.assert_allclose(np.abs(biases), 2.5, atol=0.02)
    assert float(np.mean([e.std() for e in eyaw])) == pytest.approx(0.5, rel=0.05)
    # White noise of the GPS: the sample-to-sample change has std sqrt(2) * 0.3 m.
    dx = np.concatenate([np.diff(e) for e in ex])
    assert float(np.std(dx)) == pytest.approx(math.sqrt(2) * 0.3, rel=0.05)


def test_battery_drains_at_the_configured_power() -> None:
    """At 100 W from 77 Wh, half an hour of flight uses 64.9 % of the battery."""
    tr = Trajectory(Route(np.array([[0.0, 0.0], [100.0, 0.0]]), loop=True), DroneParams())
    tel, _ = simulate_telemetry(tr, REGION, 1800.0, 0.0, 0)
    assert float(tel.extra["battery_pct"][-1]) == pytest.approx(100 - 100 * 50 / 77)
    assert len(tel) == 18001


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"speed_mps": 0.0}, "speed_mps must be a finite number > 0"),
        ({"speed_mps": 40.0}, "speed_mps must be <= 30"),
        ({"gps_bias_m": -1.0}, "gps_bias_m must be a finite number >= 0"),
        ({"alt_m": 900.0}, "alt_m must be <= 500"),
    ],
)
def test_drone_params_reject_bad_values(kw: dict[str, float], match: str) -> None:
    """Each invalid drone parameter raises ParamError naming the fault."""
    with pytest.raises(ParamError, match=match):
        DroneParams(**kw)


def test_route_needs_two_distinct_points() -> None:
    """A route of one repeated point is refused."""
    with pytest.raises(ParamError, match="2 distinct waypoints"):
        Route(np.array([[1.0, 1.0], [1.0, 1.0]]))
