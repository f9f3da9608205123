"""A stock pymavlink ``mavutil`` client (not our controller) flies the simulated vehicle.

This is the check that the simulator speaks MAVLink and not just our dialect of it: the
client does what a ground-station script does against ArduCopter SITL, message by message.
"""

from __future__ import annotations

import math

import pytest

from skyquery.fleet.clock import SimClock
from skyquery.fleet.mavlink_env import mav, mavutil
from skyquery.fleet.physics import SimVehicle, VehicleParams
from skyquery.fleet.vehicle_sim import SimRunner, VehicleServer

HOME = (-83.5380, 41.6530)
SPEEDUP = 20.0


def _wait(conn, kind: str, clock: SimClock, timeout_s: float = 20.0, **cond):  # type: ignore[no-untyped-def]
    """The next message of ``kind`` whose fields match ``cond``, within ``timeout_s`` sim s."""
    deadline = clock.deadline(timeout_s)
    while not deadline.expired():
        m = conn.recv_match(type=kind, blocking=True, timeout=0.05)
        if m is not None and all(getattr(m, k) == v for k, v in cond.items()):
            return m
    raise AssertionError(f"no {kind} {cond} within {timeout_s} s")


@pytest.fixture()
def sim(request):  # type: ignore[no-untyped-def]
    clock = SimClock(SPEEDUP)
    fix_after_s = getattr(request, "param", 2.0)
    params = VehicleParams(gps_error_m=0.0, gps_fix_after_s=fix_after_s)
    v = SimVehicle(*HOME, seed=3, params=params, start_s=clock.now_s())
    srv = VehicleServer(v, clock, tcp_port=0)
    with SimRunner([srv], clock):
        yield clock, v, srv


def test_stock_client_uploads_and_flies_a_mission(sim) -> None:  # type: ignore[no-untyped-def]
    """Heartbeat, mission upload by MISSION_COUNT/REQUEST_INT/ITEM_INT/ACK, GUIDED, arm,
    takeoff, MISSION_START, items reached in order, RTL home, landed and disarmed."""
    clock, _v, srv = sim
    conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{srv.tcp_port}", source_system=255)
    try:
        hb = conn.wait_heartbeat(timeout=5)
        assert hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.type == mav.MAV_TYPE_QUADROTOR
        tgt = (conn.target_system, conn.target_component)
        clock.sleep(3.0)  # the GPS gets its fix
        # Waypoints 60 m north and 60 m north-east of home at 20 m, then RTL.
        dlat = 60.0 / 111_000.0
        dlon = 60.0 / (111_000.0 * math.cos(math.radians(HOME[1])))
        wps = [
            (mav.MAV_CMD_NAV_WAYPOINT, HOME[1], HOME[0], 0.0),  # 0: home
            (mav.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 20.0),
            (mav.MAV_CMD_NAV_WAYPOINT, HOME[1] + dlat, HOME[0], 20.0),
            (mav.MAV_CMD_NAV_WAYPOINT, HOME[1] + dlat, HOME[0] + dlon, 20.0),
            (mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, 0.0, 0.0),
        ]
        conn.mav.mission_count_send(*tgt, len(wps), mav.MAV_MISSION_TYPE_MISSION)
        for _ in wps:
            req = _wait(conn, "MISSION_REQUEST_INT", clock)
            cmd, lat, lon, alt = wps[req.seq]
            conn.mav.mission_item_int_send(
                *tgt, req.seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1,
                0, 0, 0, 0, int(lat * 1e7), int(lon * 1e7), alt,
            )  # fmt: skip
        ack = _wait(conn, "MISSION_ACK", clock)
        assert ack.type == mav.MAV_MISSION_ACCEPTED
        # Download it back: the same items.
        conn.mav.mission_request_list_send(*tgt)
        assert _wait(conn, "MISSION_COUNT", clock).count == len(wps)
        conn.mav.mission_request_int_send(*tgt, 3)
        item = _wait(conn, "MISSION_ITEM_INT", clock, seq=3)
        assert item.x == int(wps[3][1] * 1e7) and item.y == int(wps[3][2] * 1e7)

        conn.set_mode("GUIDED")  # mavutil maps the name through ArduCopter's table
        _wait(conn, "HEARTBEAT", clock, custom_mode=4)
        conn.arducopter_arm()
        ack = _wait(conn, "COMMAND_ACK", clock, command=mav.MAV_CMD_COMPONENT_ARM_DISARM)
        assert ack.result == mav.MAV_RESULT_ACCEPTED
        conn.mav.command_long_send(*tgt, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 20.0)
        ack = _wait(conn, "COMMAND_ACK", clock, command=mav.MAV_CMD_NAV_TAKEOFF)
        assert ack.result == mav.MAV_RESULT_ACCEPTED
        conn.mav.command_long_send(*tgt, mav.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
        _wait(conn, "HEARTBEAT", clock, custom_mode=3)
        reached = [_wait(conn, "MISSION_ITEM_REACHED", clock, 60.0).seq for _ in range(3)]
        assert reached == [1, 2, 3]
        # RTL: the vehicle lands at home and disarms itself.
        _wait(conn, "EXTENDED_SYS_STATE", clock, 120.0, landed_state=mav.MAV_LANDED_STATE_ON_GROUND)
        hb = _wait(conn, "HEARTBEAT", clock)
        assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        pos = _wait(conn, "GLOBAL_POSITION_INT", clock)
        assert abs(pos.lat / 1e7 - HOME[1]) * 111_000 < 1.0
        assert abs(pos.relative_alt) < 100  # mm
    finally:
        conn.close()


@pytest.mark.parametrize("sim", [1e6], indirect=True)  # the GPS never gets a fix
def test_stock_client_is_refused_arming_before_gps_fix(sim) -> None:  # type: ignore[no-untyped-def]
    """Arming before the GPS fix is DENIED in COMMAND_ACK, with ArduCopter's PreArm text."""
    clock, v, srv = sim
    conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{srv.tcp_port}", source_system=255)
    try:
        conn.wait_heartbeat(timeout=5)
        conn.set_mode("GUIDED")
        conn.arducopter_arm()
        # ArduPilot sends the reason first, then the refusal.
        assert "PreArm: Need 3D Fix" in _wait(conn, "STATUSTEXT", clock).text
        ack = _wait(conn, "COMMAND_ACK", clock, command=mav.MAV_CMD_COMPONENT_ARM_DISARM)
        assert ack.result == mav.MAV_RESULT_DENIED
        assert not v.armed
    finally:
        conn.close()
