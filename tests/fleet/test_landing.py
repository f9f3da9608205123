"""The landing controller by hand: its states, commands, the lost-marker fallback, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.fleet.aruco import MarkerFix
from skyquery.fleet.landing import LandingController, LandingParams
from skyquery.fleet.pid import PIDParams

#: Proportional only, so that every command is a hand value: 1 m/s per metre, at most 2 m/s.
P_ONLY = LandingParams(pid=PIDParams(kp=1.0, out_limit=2.0))


def fix_at(east_m: float, north_m: float) -> MarkerFix:
    """A fix that puts the pad ``(east_m, north_m)`` from the vehicle."""
    return MarkerFix(
        marker_id=0,
        corners_px=np.zeros((4, 2)),
        east_m=east_m,
        north_m=north_m,
        forward_m=north_m,
        right_m=east_m,
        angle_x_rad=0.0,
        angle_y_rad=0.0,
        size_x_rad=0.1,
        size_y_rad=0.1,
        distance_m=10.0,
        range_pnp_m=10.0,
    )


def test_aligned_descends_and_centres() -> None:
    """Within the cone (2 m at 10 m) it descends at descent_mps and steers kp * offset."""
    c = LandingController(P_ONLY)
    cmd = c.update(fix_at(0.5, -0.25), alt_m=10.0, now_s=0.0)
    assert (cmd.state, cmd.vx_mps, cmd.vy_mps, cmd.vz_mps) == ("descend", 0.5, -0.25, -0.8)


def test_outside_the_cone_holds_altitude_at_bounded_speed() -> None:
    """3 m off at 10 m: hold the altitude; the speed is bounded by out_limit as a vector."""
    c = LandingController(P_ONLY)
    cmd = c.update(fix_at(3.0, 0.0), alt_m=10.0, now_s=0.0)
    assert (cmd.state, cmd.vx_mps, cmd.vz_mps) == ("hold", 2.0, 0.0)
    cmd = LandingController(P_ONLY).update(fix_at(3.0, 3.0), alt_m=10.0, now_s=0.0)
    assert (cmd.vx_mps, cmd.vy_mps) == pytest.approx((math.sqrt(2.0), math.sqrt(2.0)))


def test_descent_slows_near_the_ground() -> None:
    """Half-way between commit (1.2 m) and slow (3 m) altitude: 0.5 + 0.5 * 0.3 = 0.65 m/s."""
    cmd = LandingController(P_ONLY).update(fix_at(0.0, 0.0), alt_m=2.1, now_s=0.0)
    assert cmd.vz_mps == pytest.approx(-0.65)


def test_final_descent_needs_the_tolerance_then_flies_on_the_estimate() -> None:
    """At 1 m: 0.3 m off holds; 0.05 m off commits; then velocities carry the estimate."""
    c = LandingController(P_ONLY)
    assert c.update(fix_at(0.3, 0.0), alt_m=1.0, now_s=0.0).state == "hold"
    cmd = c.update(fix_at(0.05, 0.0), alt_m=1.0, now_s=0.1)
    assert (cmd.state, cmd.vz_mps) == ("final", -0.5)
    # No more fixes (the marker is too close to see): 0.5 s at 0.1 m/s east eats the 5 cm.
    cmd = c.update(None, alt_m=0.75, now_s=0.6, vel_enu_mps=(0.1, 0.0))
    assert cmd.state == "final"
    assert c.estimate_m == pytest.approx((0.0, 0.0))
    assert cmd.vx_mps == pytest.approx(0.0)
    cmd = c.update(None, alt_m=0.01, now_s=2.0, vel_enu_mps=(0.0, 0.0))
    assert (cmd.state, cmd.vx_mps, cmd.vy_mps, cmd.vz_mps) == ("landed", 0.0, 0.0, 0.0)
    assert c.update(fix_at(1.0, 1.0), alt_m=0.5, now_s=2.1).state == "landed"


def test_lost_marker_holds_climbs_searches_then_lands_on_gps() -> None:
    """Lost at t=0: a stale fix counts 0.5 s, then hold, climb from 1 s, GPS landing at 12 s."""
    c = LandingController(P_ONLY)
    gps = (1.0, -0.5)
    assert c.update(fix_at(0.2, 0.0), alt_m=8.0, now_s=0.0).state == "descend"
    assert c.update(None, alt_m=8.0, now_s=0.3, gps_offset_m=gps).state == "descend"
    cmd = c.update(None, alt_m=8.0, now_s=0.8, gps_offset_m=gps)
    assert (cmd.state, cmd.vx_mps, cmd.vz_mps) == ("hold", 0.0, 0.0)
    cmd = c.update(None, alt_m=8.0, now_s=1.5, gps_offset_m=gps)
    assert (cmd.state, cmd.vx_mps, cmd.vy_mps, cmd.vz_mps) == ("search", 1.0, -0.5, 0.6)
    # The climb stops at search_alt_m (15 m).
    assert c.update(None, alt_m=14.8, now_s=6.0).vz_mps == pytest.approx(0.2)
    assert c.update(None, alt_m=15.0, now_s=7.0).vz_mps == 0.0
    cmd = c.update(None, alt_m=15.0, now_s=12.5, gps_offset_m=gps)
    assert (cmd.state, cmd.vx_mps, cmd.vy_mps, cmd.vz_mps) == ("gps_fallback", 1.0, -0.5, -0.8)
    # Seen again high up: the precision landing resumes; below commit_alt_m it would not.
    assert c.update(fix_at(0.1, 0.1), alt_m=9.0, now_s=13.0).state == "descend"


def test_gps_fallback_is_kept_near_the_ground() -> None:
    """A fix below commit_alt_m does not pull a GPS landing back into precision mode."""
    c = LandingController(P_ONLY)
    c.update(None, alt_m=3.0, now_s=0.0)
    assert c.update(None, alt_m=3.0, now_s=12.5).state == "gps_fallback"
    assert c.update(fix_at(0.0, 0.0), alt_m=1.0, now_s=13.0).state == "gps_fallback"


def test_search_without_gps_or_estimate_holds_position() -> None:
    """Nothing to steer by while searching: zero horizontal speed, climbing."""
    c = LandingController(P_ONLY)
    c.update(None, alt_m=5.0, now_s=0.0)
    cmd = c.update(None, alt_m=5.0, now_s=2.0)
    assert (cmd.state, cmd.vx_mps, cmd.vy_mps, cmd.vz_mps) == ("search", 0.0, 0.0, 0.6)


def test_velocities_carry_a_lost_fix_until_the_search() -> None:
    """With velocities the estimate moves with the vehicle: 0.5 s at 0.2 m/s north."""
    c = LandingController(P_ONLY)
    c.update(fix_at(0.0, 0.3), alt_m=6.0, now_s=0.0)
    cmd = c.update(None, alt_m=6.0, now_s=0.5, vel_enu_mps=(0.0, 0.2))
    assert c.estimate_m == pytest.approx((0.0, 0.2))
    assert (cmd.state, cmd.vy_mps) == ("descend", pytest.approx(0.2))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"descent_mps": 0.0}, "descent_mps must be a finite number > 0, got 0.0"),
        ({"final_descent_mps": 1.0}, r"final_descent_mps \(1.0\) must be at most descent_mps"),
        ({"commit_alt_m": 20.0}, "landed_alt_m < commit_alt_m < search_alt_m"),
        ({"lost_hold_s": 20.0}, r"lost_hold_s \(20.0\) must be below search_timeout_s"),
        ({"align_slope": -0.1}, "align_slope must be a finite number >= 0"),
        ({"land_tolerance_m": math.inf}, "land_tolerance_m must be a finite number > 0"),
    ],
)
def test_bad_params(kwargs: dict[str, float], match: str) -> None:
    """Each bad speed, height or timeout is refused with what was expected."""
    with pytest.raises(ParamError, match=match):
        LandingParams(**kwargs)


def test_bad_updates() -> None:
    """A non-finite altitude and time going backwards are refused."""
    c = LandingController()
    with pytest.raises(ParamError, match="finite alt_m and now_s, got nan"):
        c.update(None, alt_m=math.nan, now_s=0.0)
    c.update(None, alt_m=5.0, now_s=3.0)
    with pytest.raises(ParamError, match=r"non-decreasing times, got 2\.0 after 3\.0"):
        c.update(None, alt_m=5.0, now_s=2.0)


def test_lost_time_counts_from_the_last_fix_even_at_time_zero() -> None:
    """A fix at t = 0 after updates at t < 0: lost for 0.3 s is still a current fix."""
    c = LandingController(P_ONLY)
    c.update(None, alt_m=8.0, now_s=-5.0)
    c.update(fix_at(0.2, 0.0), alt_m=8.0, now_s=0.0)
    assert c.update(None, alt_m=8.0, now_s=0.3).state == "descend"


def test_gps_fallback_without_gps_goes_straight_down() -> None:
    """No GPS offset given: the GPS landing ignores a carried estimate and only descends."""
    c = LandingController(P_ONLY)
    c.update(fix_at(0.5, 0.5), alt_m=8.0, now_s=0.0)
    cmd = c.update(None, alt_m=8.0, now_s=12.5, vel_enu_mps=(0.0, 0.0))
    assert (cmd.state, cmd.vx_mps, cmd.vy_mps, cmd.vz_mps) == ("gps_fallback", 0.0, 0.0, -0.8)
