"""The simulated vehicle without MAVLink: autopilot behaviour against hand-computed answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _plans import ANCHOR, REGION

from skyquery.errors import ParamError
from skyquery.fleet.clock import SimClock
from skyquery.fleet.physics import (
    CMD_NAV_LAND,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    NavItem,
    SimVehicle,
    VehicleParams,
    VehicleRejectedError,
    WindParams,
)


def _flying(alt_m: float = 10.0, **kw: object) -> SimVehicle:
    v = SimVehicle(*ANCHOR, region=REGION, start_s=0.0, **kw)  # type: ignore[arg-type]
    v.step(3.0)
    v.set_mode("GUIDED")
    v.arm()
    v.takeoff(alt_m)
    v.step(alt_m / 2.5 + 6.0)
    return v


def _run_until(v: SimVehicle, done, limit_s: float = 600.0) -> None:  # type: ignore[no-untyped-def]
    t = 0.0
    while not done() and t < limit_s:
        v.step(0.1)
        t += 0.1
    assert done(), f"not done after {limit_s} s"


def test_takeoff_reaches_the_altitude_at_the_climb_rate() -> None:
    """NAV_TAKEOFF to 10 m at 2.5 m/s: 10 m after about 4 s plus the velocity lag."""
    v = _flying(10.0, gps_error_m=0.0)
    assert v.true_position_enu_m()[2] == pytest.approx(10.0, abs=0.05)
    assert not v.on_ground and v.armed and v.mode == "GUIDED"


def test_arming_checks_refuse_with_arducopter_reasons() -> None:
    """No fix yet, a non-armable mode, a flat battery: each refused with its PreArm text."""
    v = SimVehicle(*ANCHOR, start_s=0.0)
    v.set_mode("GUIDED")
    with pytest.raises(VehicleRejectedError, match="PreArm: Need 3D Fix"):
        v.arm()
    v.step(3.0)
    v.set_mode("RTL")
    with pytest.raises(VehicleRejectedError, match=r"Mode not armable \(RTL\)"):
        v.arm()
    low = SimVehicle(*ANCHOR, start_s=0.0, battery_pct=10.0)
    low.step(3.0)
    low.set_mode("GUIDED")
    with pytest.raises(VehicleRejectedError, match="Battery below minimum"):
        low.arm()
    with pytest.raises(VehicleRejectedError, match="AUTO needs a mission"):
        v.set_mode("AUTO")


def test_gps_only_landing_is_off_by_the_gps_bias() -> None:
    """RTL lands where the GPS says home is: the true error equals the bias change since
    arming (the navigation filter is the true position plus the bias)."""
    errs = []
    for seed in range(6):
        v = _flying(10.0, seed=seed, gps_error_m=2.0)
        v.goto_enu(60.0, 0.0, 10.0)
        v.step(200.0)  # long enough for the bias to move (tau 120 s)
        v.set_mode("RTL")
        _run_until(v, lambda v=v: v.on_ground)
        x, y, _ = v.true_position_enu_m()
        errs.append(math.hypot(x, y))
        assert not v.armed  # disarmed on touchdown
    assert 0.3 < float(np.median(errs)) < 4.0


@pytest.mark.parametrize(("gust_mps", "tol_m"), [(0.0, 0.05), (0.5, 0.5)])
def test_landing_target_centres_the_land_on_the_pad(gust_mps: float, tol_m: float) -> None:
    """With fresh LANDING_TARGET fixes (the true offset), LAND touches down on the pad
    despite 2 m of GPS error: within 5 cm in calm air, within 0.5 m in 0.5 m/s gusts
    (the autopilot's position loop lags the gusts)."""
    v = _flying(10.0, seed=4, gps_error_m=2.0, wind=WindParams(1.0, 0.0, gust_mps, 3.0))
    pad = (3.0, -2.0)
    v.set_mode("LAND")
    while not v.on_ground:
        x, y, _ = v.true_position_enu_m()
        v.landing_target(pad[0] - x, pad[1] - y)
        v.step(0.1)
    x, y, _ = v.true_position_enu_m()
    assert math.hypot(x - pad[0], y - pad[1]) < tol_m


def test_guided_velocity_lapses_after_three_seconds() -> None:
    """A velocity target moves the vehicle at that speed, then stops after GUID_TIMEOUT."""
    v = _flying(10.0, gps_error_m=0.0)
    x0 = v.true_position_enu_m()[0]
    v.set_velocity_target(2.0, 0.0, 0.0)
    v.step(2.0)
    assert v.true_velocity_enu_mps()[0] == pytest.approx(2.0, abs=0.1)
    v.step(8.0)
    assert abs(v.true_velocity_enu_mps()[0]) < 0.1
    assert v.true_position_enu_m()[0] - x0 == pytest.approx(5.6, abs=0.8)


def test_mission_in_auto_reaches_items_in_order_and_lands() -> None:
    """AUTO: takeoff, two waypoints, NAV_LAND; reached events 1, 2, 3 in order."""
    v = SimVehicle(*ANCHOR, region=REGION, start_s=0.0, gps_error_m=0.0)
    lon, lat = REGION.to_lonlat([50.0, 50.0], [0.0, 50.0])
    v.upload_mission([
        NavItem(CMD_NAV_WAYPOINT, *ANCHOR),
        NavItem(CMD_NAV_TAKEOFF, alt_m=15.0),
        NavItem(CMD_NAV_WAYPOINT, float(lon[0]), float(lat[0]), 15.0),
        NavItem(CMD_NAV_WAYPOINT, float(lon[1]), float(lat[1]), 15.0),
        NavItem(CMD_NAV_LAND, float(lon[1]), float(lat[1]), 0.0),
    ])  # fmt: skip
    v.step(3.0)
    v.set_mode("GUIDED")
    v.arm()
    v.takeoff(15.0)
    v.set_mode("AUTO")
    _run_until(v, lambda: v.on_ground)
    reached = [e.seq for e in v.pop_events() if e.kind == "reached"]
    assert reached == [1, 2, 3]
    x, y, _ = v.true_position_enu_m()
    assert math.hypot(x - 50.0, y - 50.0) < 0.1


def test_battery_failsafe_returns_then_lands() -> None:
    """Under 15% the vehicle switches to RTL by itself, and says so."""
    v = _flying(10.0, battery_pct=16.0, params=VehicleParams(arm_min_pct=10.0))
    v.goto_enu(300.0, 0.0, 10.0)
    _run_until(v, lambda: v.mode == "RTL", 600.0)
    texts = [e.text for e in v.pop_events() if e.kind == "text"]
    assert any("Battery Failsafe: low battery" in t for t in texts)


def test_head_wind_costs_energy() -> None:
    """The same leg against a 6 m/s head wind uses more energy than in calm air."""
    used = []
    for wind in (WindParams(), WindParams(-6.0, 0.0)):
        v = _flying(10.0, gps_error_m=0.0, wind=wind)
        e0 = v.battery.used_wh
        v.goto_enu(200.0, 0.0, 10.0)
        v.step(40.0)
        used.append(v.battery.used_wh - e0)
    assert used[1] > used[0] * 1.2


def test_charger_charges_only_on_it() -> None:
    """Landed and disarmed within its radius the battery charges; 3 m away it does not."""
    for offset_m, charges in ((0.0, True), (3.0, False)):
        lon, lat = REGION.to_lonlat([offset_m], [0.0])
        v = SimVehicle(*ANCHOR, region=REGION, start_s=0.0, battery_pct=50.0)
        v.add_charger(float(lon[0]), float(lat[0]), radius_m=1.0)
        v.step(60.0)
        assert (v.battery.remaining_pct > 50.5) is charges
        assert v.battery.charging is charges


def test_a_disarmed_vehicle_on_the_ground_takes_long_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    """With ``ground_substep_s=1``, on its charger and disarmed, 600 s take 600 substeps
    (not 30 000) and charge exactly ``charge_power_w * 600 s``; armed, 20 ms substeps."""
    from skyquery.fleet import physics

    params = VehicleParams(ground_substep_s=1.0)
    v = SimVehicle(*ANCHOR, region=REGION, start_s=0.0, battery_pct=30.0, params=params)
    v.add_charger(*ANCHOR, radius_m=1.0)
    calls = [0]
    sub = SimVehicle._substep

    def counted(self: SimVehicle, dt: float) -> None:
        calls[0] += 1
        sub(self, dt)

    monkeypatch.setattr(SimVehicle, "_substep", counted)
    used0 = v.battery.used_wh
    v.step(600.0)
    assert calls[0] == 600
    want_wh = v.params.charge_power_w * 600.0 / 3600.0
    assert used0 - v.battery.used_wh == pytest.approx(want_wh, rel=1e-9)
    v.set_mode("GUIDED")
    v.arm()
    calls[0] = 0
    v.step(1.0)
    assert calls[0] == round(1.0 / physics.MAX_SUBSTEP_S)


def test_bad_parameters_are_refused() -> None:
    """Negative speeds, inverted battery thresholds and bad steps are ParamErrors."""
    with pytest.raises(ParamError, match="vehicle max_speed_mps must be a finite number > 0"):
        VehicleParams(max_speed_mps=-1.0)
    with pytest.raises(ParamError, match="vehicle ground_substep_s must be at most 10 s"):
        VehicleParams(ground_substep_s=60.0)
    with pytest.raises(ParamError, match="crit <= low"):
        VehicleParams(fs_batt_crit_pct=30.0)
    with pytest.raises(ParamError, match="wind gust_std_mps must be >= 0"):
        WindParams(gust_std_mps=-1.0)
    with pytest.raises(ParamError, match="expected a step >= 0 s"):
        SimVehicle(*ANCHOR).step(-1.0)
    with pytest.raises(ParamError, match=r"expected a clock speed-up in \(0, 1000\]"):
        SimClock(0.0)


def test_manual_clock_and_deadline() -> None:
    """A manual clock moves only when advanced; a deadline expires in simulated time."""
    c = SimClock(None, start_s=10.0)
    d = c.deadline(2.0)
    c.advance(1.0)
    assert not d.expired() and c.now_s() == 11.0
    c.sleep(1.0)
    assert d.expired()
