"""One drone's mission over MAVLink against the simulated vehicle: the nominal life and
every failsafe, each ending with the vehicle on the ground and disarmed."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from _plans import ANCHOR, REGION, plan
from _sim import TEST_MISSION, TEST_VEHICLE, mission, rig, states, when

from skyquery.fleet.mission import MissionParams, State
from skyquery.flight.io import read_flight_dir

FULL = [
    "preflight", "takeoff", "survey", "return", "precision_landing", "charging", "upload",
    "idle",
]  # fmt: skip


def _on_ground_disarmed(r) -> None:  # type: ignore[no-untyped-def]
    assert r.vehicle.on_ground and not r.vehicle.armed
    assert r.vehicle.true_position_enu_m()[2] == 0.0


def test_nominal_mission_flies_lands_charges_and_writes_the_flight(tmp_path: Path) -> None:
    """Every state in order; all waypoints reached; telemetry at 10 Hz along the route; the
    flight directory reads back; the vehicle lands near the pad and charges."""
    with rig(battery_pct=90.0) as r:
        p = plan()
        m = mission(r, p, tmp_path)
        res = m.run()
        assert states(m) == FULL, [e.reason for e in m.events]
        assert res.state is State.IDLE and res.flight_dir is not None
        _on_ground_disarmed(r)
        assert r.vehicle.battery.remaining_pct >= TEST_MISSION.charge_to_pct
        # Items 3 and 4 are the two waypoints (0 home, 1 takeoff, 2 speed).
        assert r.link.status.reached[-2:] == [3, 4]
        x, y, _ = r.vehicle.true_position_enu_m()
        assert math.hypot(x, y) < 2.0  # GPS landing with 0.3 m GPS error
        fd = read_flight_dir(res.flight_dir, require_media=False)
        tel = fd.telemetry
        assert fd.flight.drone == "d1" and fd.flight.region.anchor_lon == ANCHOR[0]
        dt = np.diff(tel.t)
        assert np.allclose(np.median(dt), 0.1, atol=1e-3)
        # The recorded track passes both waypoints within the WP radius (2 m, on the
        # vehicle's GPS estimate), the GPS error twice (estimate and recorded fix: 0.3 m
        # each) and half a sample's spacing (8 m/s at 10 Hz: 0.4 m): 3.0 m. (2.5 m failed
        # once in CI, at 2.69 m, on a loaded machine.)
        tx, ty = REGION.to_local(tel.lon, tel.lat)
        for wx, wy in p.waypoints_m():
            assert np.min(np.hypot(tx - wx, ty - wy)) < 3.0
        assert np.all(np.abs(tel.alt_m - p.alt_m) < 1.5)
        # Events are JSON-able, and stream in order.
        d = m.events[0].to_dict()
        assert d["state"] == "preflight" and d["previous"] == "idle"


def test_low_battery_returns_early(tmp_path: Path) -> None:
    """Starting at 38% with a long route, the mission turns home before the last
    waypoint, lands and disarms; the vehicle's own failsafe (15%) never fires."""
    far = tuple((200.0 * (k % 2), 60.0 * k) for k in range(8))
    with rig(battery_pct=38.0, charger=False) as r:
        params = MissionParams(min_start_pct=35.0, reserve_pct=30.0, charge_check_s=30.0)
        m = mission(r, plan(points_m=far, radius_m=900.0), tmp_path, params)
        res = m.run()
        ret = next(e for e in m.events if e.state == "return")
        assert ret.reason.startswith("low battery"), ret.reason
        assert len(plan(points_m=far).waypoints) + 2 not in r.link.status.reached
        assert not any("Battery Failsafe" in t for t in r.link.status.texts)
        assert res.state is State.IDLE
        _on_ground_disarmed(r)


def test_operator_abort_in_the_air_returns_home(tmp_path: Path) -> None:
    """An abort during the survey returns at once, lands and still uploads the flight."""
    with rig() as r:
        m = mission(r, plan(points_m=((150.0, 0.0), (150.0, 150.0))), tmp_path)
        when(m, "survey", lambda: m.abort("operator abort"))
        res = m.run()
        assert next(e for e in m.events if e.state == "return").reason == "operator abort"
        assert 4 not in r.link.status.reached
        assert res.state is State.IDLE and res.flight_dir is not None
        _on_ground_disarmed(r)


def test_operator_abort_before_takeoff_fails_without_arming(tmp_path: Path) -> None:
    """An abort during preflight fails the mission; the vehicle never arms."""
    with rig() as r:
        m = mission(r, plan(), tmp_path)
        m.abort("operator abort")
        res = m.run()
        assert res.state is State.FAILED and "aborted before takeoff" in res.reason
        assert not any(e.kind == "armed" for e in r.vehicle.pop_events())
        _on_ground_disarmed(r)


def test_geofence_violation_is_rejected_before_upload(tmp_path: Path) -> None:
    """A waypoint 600 m out with a 500 m fence fails preflight; nothing is uploaded."""
    with rig() as r:
        m = mission(r, plan(points_m=((40.0, 0.0), (600.0, 0.0)), radius_m=500.0), tmp_path)
        res = m.run()
        assert res.state is State.FAILED
        assert "waypoint 1" in res.reason and "fence radius 500 m" in res.reason
        assert r.vehicle.mission_items == []
        _on_ground_disarmed(r)


def test_failed_upload_is_retried_then_succeeds(tmp_path: Path) -> None:
    """Two lost MISSION_COUNTs: the upload succeeds on its third attempt, and says so."""
    with rig(relay=True) as r:
        assert r.relay is not None
        r.relay.drop["MISSION_COUNT"] = 2
        m = mission(r, plan(), tmp_path)
        res = m.run()
        assert r.relay.dropped["MISSION_COUNT"] == 2
        up = next(e for e in m.events if e.reason.startswith("mission of"))
        assert up.detail["attempts"] == 3
        assert res.state is State.IDLE


def test_failed_upload_is_reported_after_its_retries(tmp_path: Path) -> None:
    """Every MISSION_ITEM_INT lost: after 4 attempts the mission fails with the reason,
    and the vehicle never leaves the ground."""
    with rig(relay=True) as r:
        assert r.relay is not None
        r.relay.drop["MISSION_ITEM_INT"] = 10**6
        m = mission(r, plan(), tmp_path)
        res = m.run()
        assert res.state is State.FAILED
        assert "mission upload" in res.reason and "after 4 attempts" in res.reason
        assert r.vehicle.mission_items == []
        _on_ground_disarmed(r)


def test_link_lost_makes_the_vehicle_return(tmp_path: Path) -> None:
    """The link goes silent after the first waypoint: the vehicle's GCS failsafe flies it
    home (RTL); the link returns, the mission follows the RTL down and uploads."""
    with rig(relay=True) as r:
        rl = r.relay
        assert rl is not None
        m = mission(r, plan(points_m=((100.0, 0.0), (100.0, 150.0), (0.0, 150.0))), tmp_path)

        def cut() -> None:
            while r.vehicle.mission_current < 4:  # past the first waypoint (item 3)
                time.sleep(0.005)
            rl.cut = True
            r.clock.sleep(120.0)  # beyond the failsafe's 2 s wall-time floor at 25x
            rl.cut = False

        threading.Thread(target=cut, daemon=True).start()
        res = m.run()
        lost = [e for e in m.events if e.detail.get("link_lost")]
        assert lost and lost[0].state == "survey"
        ret = next(e for e in m.events if e.state == "return")
        assert ret.reason.startswith("link lost")
        assert ret.detail["vehicle_mode"] == "RTL"  # the vehicle's own GCS failsafe
        assert 5 not in r.link.status.reached  # the rest of the route was not flown
        assert res.state is State.IDLE
        x, y, _ = r.vehicle.true_position_enu_m()
        assert math.hypot(x, y) < 2.0  # RTL lands at home
        _on_ground_disarmed(r)


def test_battery_too_low_to_start_fails_preflight(tmp_path: Path) -> None:
    """At 30% (below the 50% start floor) preflight refuses with the numbers."""
    with rig(battery_pct=30.0, charger=False) as r:
        res = mission(r, plan(), tmp_path).run()
        assert res.state is State.FAILED
        assert "battery at 30%, expected at least 50%" in res.reason
        _on_ground_disarmed(r)


def test_vehicle_params_used_by_tests_are_fast_charging() -> None:
    """The rig's vehicle charges at 5 kW (seconds, not an hour, of simulated time)."""
    assert TEST_VEHICLE.charge_power_w == 5000.0


def test_precision_landing_on_the_marker_over_mavlink(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the simulated downward camera, the mission lands on the world's pad by
    LANDING_TARGET fixes: closer than half a metre with 2 m of GPS error, where a GPS
    landing is off by about the GPS error."""
    from skyquery.fleet import fleet_run
    from skyquery.fleet.fleet_run import FleetParams, fly_fleet, start_sim_fleet
    from skyquery.fleet.physics import VehicleParams
    from skyquery.fleet.routefile import plan_from_cells
    from skyquery.sim.world import World, WorldParams

    world = World(WorldParams(seed=1))
    px, py = world.pad_center_m
    p = plan_from_cells("d1", world.region, 20.0, 8.0, (px, py), [(px + 30, py)], [1], [0.0])
    fleets = []

    def keep(plans, fp):  # type: ignore[no-untyped-def]
        fleets.append(start_sim_fleet(plans, fp))
        return fleets[-1]

    params = FleetParams(
        speedup=10.0,
        seed=3,
        vehicle=VehicleParams(gps_error_m=2.0, charge_power_w=5000.0),
        mission=TEST_MISSION,
    )
    monkeypatch.setattr(fleet_run, "start_sim_fleet", keep)  # to keep the vehicle
    res = fly_fleet([p], tmp_path / "out", params, world=world)
    assert res[0].state is State.IDLE
    v = fleets[0].vehicles[0]
    x, y, _ = v.true_position_enu_m()
    assert math.hypot(x - px, y - py) < 0.5
    assert next(e for e in res[0].events if e.state == "precision_landing").reason == (
        "landing on the pad's marker"
    )
