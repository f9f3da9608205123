"""A simulated multicopter that speaks standard MAVLink 2, on ArduPilot SITL's ports.

:class:`VehicleServer` puts one :class:`~skyquery.fleet.physics.SimVehicle` on the network
the way ``sim_vehicle.py -I i`` puts ArduCopter SITL there:

* it listens on **TCP 5760 + 10 i** (any number of clients), and
* it sends to **UDP 14550 + 10 i** on ``gcs_host`` (where QGroundControl, MAVProxy
  ``--master=udpin:...`` or ``mavutil.mavlink_connection("udpin:0.0.0.0:14550")`` listen),
  and answers whoever talks back on that socket.

It speaks as ArduCopter does (HEARTBEAT with MAV_AUTOPILOT_ARDUPILOTMEGA and ArduCopter's
``custom_mode``), so a stock ground station sees a copter. Streams, in simulated time
(change them with MAV_CMD_SET_MESSAGE_INTERVAL): HEARTBEAT, SYS_STATUS, GPS_RAW_INT,
BATTERY_STATUS, EXTENDED_SYS_STATE, MISSION_CURRENT, HOME_POSITION, SYSTEM_TIME at 1 Hz; VFR_HUD at
4 Hz; GLOBAL_POSITION_INT and ATTITUDE at 10 Hz. It accepts COMMAND_LONG and COMMAND_INT
(arm/disarm, DO_SET_MODE, NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH, MISSION_START,
DO_CHANGE_SPEED, SET_MESSAGE_INTERVAL, REQUEST_MESSAGE), SET_MODE, the mission protocol
(:mod:`skyquery.fleet.sim_mission`), SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT,
LANDING_TARGET, and a read-only PARAM protocol over the autopilot's settings.

:class:`SimRunner` drives several servers from one thread over one shared
:class:`~skyquery.fleet.clock.SimClock`, so all vehicles of a run live in one time.
"""

from __future__ import annotations

import contextlib
import math
import selectors
import socket
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from skyquery.errors import ParamError
from skyquery.fleet.clock import Deadline, SimClock
from skyquery.fleet.mavlink_env import mav
from skyquery.fleet.modes import MODES, mode_by_number
from skyquery.fleet.physics import SimVehicle, VehicleEvent, VehicleRejectedError
from skyquery.fleet.sim_mission import MissionServer
from skyquery.fleet.sim_params import param_table

#: ArduPilot SITL's port scheme: instance i serves TCP 5760 + 10 i, sends to UDP 14550 + 10 i.
SITL_TCP_BASE = 5760
SITL_UDP_BASE = 14550
SITL_PORT_STEP = 10
#: Default stream rates (Hz, simulated time), by message name.
DEFAULT_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "GPS_RAW_INT": 1.0,
    "BATTERY_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 1.0,
    "MISSION_CURRENT": 1.0,
    "HOME_POSITION": 1.0,
    "SYSTEM_TIME": 1.0,
    "VFR_HUD": 4.0,
    "GLOBAL_POSITION_INT": 10.0,
    "ATTITUDE": 10.0,
}
_MSG_NAME_BY_ID = {
    getattr(mav, f"MAVLINK_MSG_ID_{n}"): n for n in (*DEFAULT_RATES_HZ, "AUTOPILOT_VERSION")
}
#: What AUTOPILOT_VERSION claims (the capabilities this simulator really has).
CAPABILITIES = (
    mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
_FORCE_ARM_MAGIC = 21196


def sitl_ports(instance: int) -> tuple[int, int]:
    """``(tcp_port, udp_out_port)`` of SITL instance ``instance`` (0 -> 5760, 14550)."""
    if not (0 <= instance <= 99):
        raise ParamError(f"expected a vehicle instance in [0, 99], got {instance}")
    return SITL_TCP_BASE + SITL_PORT_STEP * instance, SITL_UDP_BASE + SITL_PORT_STEP * instance


@dataclass
class _Peer:
    """One connection: a TCP client or the UDP ground station, with its own parser."""

    send: Callable[[bytes], None]
    parser: mav.MAVLink
    name: str


class VehicleServer:
    """One simulated vehicle on TCP and UDP (see the module docstring).

    Parameters
    ----------
    vehicle : SimVehicle
        The vehicle (its ``sysid`` is the MAVLink system id).
    clock : SimClock
        The shared clock; :meth:`poll` steps the vehicle up to ``clock.now_s()``.
    tcp_port : int or None
        The TCP port to listen on (0 picks a free one; None: no TCP).
    udp_out : tuple of (str, int) or None
        Where to send UDP (the ground station's ``udpin`` address; None: no UDP).
    host : str
        The address to listen on.
    rates_hz : mapping or None
        Stream rates at boot (Hz, simulated time) for some of :data:`DEFAULT_RATES_HZ`'s
        messages, as an autopilot's ``SRn_*`` parameters set them (a ground station can
        still change them with MAV_CMD_SET_MESSAGE_INTERVAL); None: the defaults.
    """

    def __init__(
        self,
        vehicle: SimVehicle,
        clock: SimClock,
        *,
        tcp_port: int | None = 0,
        udp_out: tuple[str, int] | None = None,
        host: str = "127.0.0.1",
        rates_hz: Mapping[str, float] | None = None,
    ) -> None:
        for name, hz in (rates_hz or {}).items():
            if name not in DEFAULT_RATES_HZ:
                raise ParamError(
                    f"expected a stream among {sorted(DEFAULT_RATES_HZ)}, got {name!r}"
                )
            if not (math.isfinite(hz) and hz >= 0):
                raise ParamError(f"expected a stream rate >= 0 Hz for {name}, got {hz!r}")
        self.vehicle = vehicle
        self.clock = clock
        self._enc = mav.MAVLink(None, srcSystem=vehicle.sysid, srcComponent=1)
        self._enc.robust_parsing = True
        self._peers: list[_Peer] = []
        self._tcp: socket.socket | None = None
        self._udp: socket.socket | None = None
        self._udp_peer: _Peer | None = None
        self._udp_dest = udp_out
        self._clients: dict[socket.socket, _Peer] = {}
        if tcp_port is not None:
            self._tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self._tcp.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                self._tcp.bind((host, tcp_port))
            except OSError as e:
                self._tcp.close()
                raise ParamError(f"cannot listen on TCP {host}:{tcp_port}: {e.strerror}") from e
            self._tcp.listen(8)
            self._tcp.setblocking(False)
        if udp_out is not None:
            self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._udp.bind((host, 0))
            self._udp.setblocking(False)
            self._udp_peer = _Peer(self._send_udp, self._parser(), f"udp:{udp_out[0]}:{udp_out[1]}")
            self._peers.append(self._udp_peer)
        self._rates_hz = {**DEFAULT_RATES_HZ, **(rates_hz or {})}
        self._next_s: dict[str, float] = {n: vehicle.t_s for n in self._rates_hz}
        self._boot_s = vehicle.t_s
        self._missions = MissionServer(self)
        self._params = param_table(vehicle.params)
        #: The GCS failsafe's timer, from the last ground-station heartbeat (none before one).
        self._gcs_deadline: Deadline | None = None
        self.closed = False

    # ------------------------------------------------------------------ network

    @property
    def tcp_port(self) -> int | None:
        """The TCP port it listens on (the real one when 0 was asked for)."""
        return None if self._tcp is None else int(self._tcp.getsockname()[1])

    @property
    def udp_port(self) -> int | None:
        """The local UDP port it sends from (and receives replies on)."""
        return None if self._udp is None else int(self._udp.getsockname()[1])

    def sockets(self) -> list[socket.socket]:
        """The sockets to wait on."""
        socks = [s for s in (self._tcp, self._udp) if s is not None]
        return socks + list(self._clients)

    def _parser(self) -> mav.MAVLink:
        p = mav.MAVLink(None)
        p.robust_parsing = True
        return p

    def _send_udp(self, data: bytes) -> None:
        if self._udp is not None and self._udp_dest is not None:
            # Nobody listening yet (ICMP port unreachable) loses the message, as a radio would.
            with contextlib.suppress(OSError):
                self._udp.sendto(data, self._udp_dest)

    def _read(self) -> None:
        if self._tcp is not None:
            while True:
                try:
                    conn, addr = self._tcp.accept()
                except (BlockingIOError, InterruptedError):
                    break
                conn.setblocking(False)
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                peer = _Peer(_tcp_sender(conn), self._parser(), f"tcp:{addr[0]}:{addr[1]}")
                self._clients[conn] = peer
                self._peers.append(peer)
        for conn, peer in list(self._clients.items()):
            while True:
                try:
                    data = conn.recv(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    data = b""
                if not data:
                    self._drop(conn)
                    break
                self._feed(peer, data)
        if self._udp is not None and self._udp_peer is not None:
            while True:
                try:
                    data, addr = self._udp.recvfrom(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    break  # an ICMP error from an earlier send
                self._udp_dest = (addr[0], addr[1])
                self._feed(self._udp_peer, data)

    def _drop(self, conn: socket.socket) -> None:
        peer = self._clients.pop(conn)
        self._peers.remove(peer)
        conn.close()

    def _feed(self, peer: _Peer, data: bytes) -> None:
        try:
            msgs = peer.parser.parse_buffer(data) or []
        except mav.MAVError:
            return  # a corrupt frame; robust parsing resynchronises on the next one
        for m in msgs:
            if m.get_type() != "BAD_DATA":
                self._handle(peer, m)

    def send(self, msg: mav.MAVLink_message, peer: _Peer | None = None) -> None:
        """Send one message to ``peer``, or to every connection."""
        data = msg.pack(self._enc)
        self._enc.seq = (self._enc.seq + 1) % 256
        for p in [peer] if peer is not None else self._peers:
            p.send(data)

    def close(self) -> None:
        """Close every socket."""
        for conn in list(self._clients):
            self._drop(conn)
        for s in (self._tcp, self._udp):
            if s is not None:
                s.close()
        self.closed = True

    # ------------------------------------------------------------------ the loop

    def poll(self) -> None:
        """Read what has arrived, step the vehicle to the clock, send what is due."""
        self._read()
        v = self.vehicle
        now = self.clock.now_s()
        # Every message that fell due since the last poll goes out with the state of its
        # own moment: a late poll (a busy machine) delays messages but never drops or
        # blurs them, so recorded telemetry keeps its rate.
        while True:
            name = min(
                self._rates_hz, key=lambda n: self._next_s[n] if self._rates_hz[n] > 0 else math.inf
            )
            due = self._next_s[name]
            if self._rates_hz[name] <= 0 or due > now:
                break
            v.step_to(due)
            self._flush_events()
            self._next_s[name] = due + 1.0 / self._rates_hz[name]
            self.send(self.telemetry(name))
        v.step_to(now)
        if self._gcs_deadline is not None and self._gcs_deadline.expired():
            v.gcs_lost()
        self._flush_events()
        self._missions.poll()

    def _flush_events(self) -> None:
        for ev in self.vehicle.pop_events():
            self._announce(ev)

    def next_due_s(self) -> float:
        """Simulated time of the next scheduled message."""
        due = [self._next_s[n] for n, hz in self._rates_hz.items() if hz > 0]
        return min(due) if due else math.inf

    def _announce(self, ev: VehicleEvent) -> None:
        if ev.kind == "reached":
            self.send(mav.MAVLink_mission_item_reached_message(ev.seq))
            self.send(self.telemetry("MISSION_CURRENT"))
        elif ev.kind == "mode":
            self.send(self.telemetry("HEARTBEAT"))
        elif ev.kind in ("armed", "disarmed", "landed"):
            self.send(self.telemetry("HEARTBEAT"))
            self.send(self.telemetry("EXTENDED_SYS_STATE"))
        if ev.kind == "text":
            self.statustext(ev.text, ev.severity)

    def statustext(self, text: str, severity: int = mav.MAV_SEVERITY_INFO) -> None:
        """Send a STATUSTEXT (cut to MAVLink's 50 characters)."""
        self.send(mav.MAVLink_statustext_message(severity, text.encode()[:50]))

    # ------------------------------------------------------------------ telemetry

    def time_boot_ms(self) -> int:
        """Milliseconds since the vehicle booted (simulated)."""
        return int((self.vehicle.t_s - self._boot_s) * 1000.0) & 0xFFFFFFFF

    def telemetry(self, name: str) -> mav.MAVLink_message:
        """The current value of stream ``name`` as a message."""
        return _TELEMETRY[name](self)

    # ------------------------------------------------------------------ commands

    def _handle(self, peer: _Peer, m: mav.MAVLink_message) -> None:
        t = m.get_type()
        if t == "HEARTBEAT":
            if m.type == mav.MAV_TYPE_GCS or m.get_srcSystem() != self.vehicle.sysid:
                self.vehicle.gcs_heartbeat()
                self._gcs_deadline = self.clock.deadline(self.vehicle.params.fs_gcs_timeout_s)
            return
        if hasattr(m, "target_system") and m.target_system not in (0, self.vehicle.sysid):
            return  # for another vehicle on a shared link
        handler = _HANDLERS.get(t)
        if handler is not None:
            handler(self, peer, m)
        elif t.startswith("MISSION_"):
            self._missions.handle(peer, m)

    def _command(self, peer: _Peer, m: mav.MAVLink_message, params: Sequence[float]) -> None:
        cmd = int(m.command)
        result = mav.MAV_RESULT_ACCEPTED
        try:
            result = self._run_command(peer, cmd, params)
        except VehicleRejectedError as e:
            self.statustext(str(e), mav.MAV_SEVERITY_WARNING)
            result = mav.MAV_RESULT_DENIED
        except ParamError as e:
            self.statustext(str(e), mav.MAV_SEVERITY_WARNING)
            result = mav.MAV_RESULT_DENIED
        self.send(
            mav.MAVLink_command_ack_message(
                cmd, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()
            ),
            peer,
        )

    def _run_command(self, peer: _Peer, cmd: int, p: Sequence[float]) -> int:
        v = self.vehicle
        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                v.arm()
            else:
                v.disarm(force=int(p[1]) == _FORCE_ARM_MAGIC)
        elif cmd == mav.MAV_CMD_DO_SET_MODE:
            mode = mode_by_number(int(p[1]))
            if mode is None:
                known = ", ".join(f"{x.name}={x.number}" for x in MODES)
                raise VehicleRejectedError(f"unknown custom mode {int(p[1])} (known: {known})")
            v.set_mode(mode.name)
        elif cmd == mav.MAV_CMD_NAV_TAKEOFF:
            v.takeoff(float(p[6]))
        elif cmd == mav.MAV_CMD_NAV_LAND:
            v.set_mode("LAND")
        elif cmd == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            v.set_mode("RTL")
        elif cmd == mav.MAV_CMD_MISSION_START:
            if not v.armed:
                raise VehicleRejectedError("MISSION_START needs an armed vehicle")
            v.set_mode("AUTO")
        elif cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = _MSG_NAME_BY_ID.get(int(p[0]))
            if name is None or name == "AUTOPILOT_VERSION":
                return int(mav.MAV_RESULT_UNSUPPORTED)
            us = float(p[1])
            hz = DEFAULT_RATES_HZ[name] if us == 0 else (0.0 if us < 0 else 1e6 / us)
            self._rates_hz[name] = hz
            self._next_s[name] = v.t_s
        elif cmd == mav.MAV_CMD_REQUEST_MESSAGE:
            name = _MSG_NAME_BY_ID.get(int(p[0]))
            if name is None:
                return int(mav.MAV_RESULT_UNSUPPORTED)
            self.send(self.telemetry(name), peer)
        elif cmd == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.send(self.telemetry("AUTOPILOT_VERSION"), peer)
        else:
            return int(mav.MAV_RESULT_UNSUPPORTED)
        return int(mav.MAV_RESULT_ACCEPTED)

    def _set_position_target_local(self, m: mav.MAVLink_message) -> None:
        v = self.vehicle
        mask = int(m.type_mask)
        use_vel = not (mask & 0b111000)
        use_pos = not (mask & 0b111)
        try:
            if use_vel:
                north, east, down = float(m.vx), float(m.vy), float(m.vz)
                if m.coordinate_frame in (mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED):
                    north, east = _body_to_ned(north, east, v.attitude.yaw_rad)
                v.set_velocity_target(east, north, -down)
            elif use_pos:
                x0, y0 = self._origin_m
                v.goto_enu(x0 + float(m.y), y0 + float(m.x), -float(m.z))
        except (VehicleRejectedError, ParamError) as e:
            self.statustext(str(e), mav.MAV_SEVERITY_WARNING)

    def _set_position_target_global(self, m: mav.MAVLink_message) -> None:
        try:
            self.vehicle.goto(m.lon_int / 1e7, m.lat_int / 1e7, float(m.alt))
        except (VehicleRejectedError, ParamError) as e:
            self.statustext(str(e), mav.MAV_SEVERITY_WARNING)

    @property
    def _origin_m(self) -> tuple[float, float]:
        """The LOCAL_NED origin: where the vehicle booted (ArduPilot's EKF origin)."""
        if not hasattr(self, "_origin"):
            p = self.vehicle.estimated_position_enu_m()
            self._origin = (float(p[0]), float(p[1]))
        return self._origin

    def _landing_target(self, m: mav.MAVLink_message) -> None:
        v = self.vehicle
        yaw = v.attitude.yaw_rad
        alt = max(float(v.true_position_enu_m()[2]), 0.1)
        if m.position_valid and m.frame in (mav.MAV_FRAME_BODY_FRD, mav.MAV_FRAME_BODY_NED):
            fwd, right = float(m.x), float(m.y)
        else:
            # ArduPilot's AC_PrecLand_Companion: angle_x is along the body's right axis,
            # angle_y against its forward axis (image x right, image y towards the tail).
            dist = float(m.distance) if m.distance > 0 else alt
            fwd, right = -math.tan(m.angle_y) * dist, math.tan(m.angle_x) * dist
        north, east = _body_to_ned(fwd, right, yaw)
        try:
            v.landing_target(east, north)
        except ParamError as e:
            self.statustext(str(e), mav.MAV_SEVERITY_WARNING)

    def _set_mode_msg(self, m: mav.MAVLink_message) -> None:
        mode = mode_by_number(int(m.custom_mode))
        try:
            if mode is None:
                raise VehicleRejectedError(f"unknown custom mode {int(m.custom_mode)}")
            self.vehicle.set_mode(mode.name)
        except VehicleRejectedError as e:
            self.statustext(str(e), mav.MAV_SEVERITY_WARNING)

    def _param_request_list(self, peer: _Peer) -> None:
        for k in range(len(self._params)):
            self.send(self._param_value(k), peer)

    def _param_value(self, k: int) -> mav.MAVLink_message:
        name, value = self._params[k]
        return mav.MAVLink_param_value_message(
            name.encode(), value, mav.MAV_PARAM_TYPE_REAL32, len(self._params), k
        )

    def _param_read(self, peer: _Peer, m: mav.MAVLink_message) -> None:
        want = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else ""
        for k, (name, _) in enumerate(self._params):
            if k == m.param_index or name == want:
                self.send(self._param_value(k), peer)
                return

    def _param_set(self, peer: _Peer, m: mav.MAVLink_message) -> None:
        want = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else ""
        for k, (name, _) in enumerate(self._params):
            if name == want:
                # The settings are read-only: echo the value in force, as ArduPilot does
                # for a parameter it refuses.
                self.statustext(f"param {name} is read-only in the simulator")
                self.send(self._param_value(k), peer)
                return


def _body_to_ned(fwd: float, right: float, yaw_rad_ccw_east: float) -> tuple[float, float]:
    """A body-frame (forward, right) vector as (north, east)."""
    c, s = math.cos(yaw_rad_ccw_east), math.sin(yaw_rad_ccw_east)
    east = fwd * c + right * s
    north = fwd * s - right * c
    return north, east


def _tcp_sender(conn: socket.socket) -> Callable[[bytes], None]:
    def send(data: bytes) -> None:
        # A client that does not read loses messages, as on a radio.
        with contextlib.suppress(OSError):
            conn.sendall(data)

    return send


_HANDLERS: dict[str, Callable[[VehicleServer, _Peer, mav.MAVLink_message], None]] = {
    "COMMAND_LONG": lambda s, p, m: s._command(
        p, m, (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
    ),
    "COMMAND_INT": lambda s, p, m: s._command(
        p, m, (m.param1, m.param2, m.param3, m.param4, m.x / 1e7, m.y / 1e7, m.z)
    ),
    "SET_MODE": lambda s, p, m: s._set_mode_msg(m),
    "SET_POSITION_TARGET_LOCAL_NED": lambda s, p, m: s._set_position_target_local(m),
    "SET_POSITION_TARGET_GLOBAL_INT": lambda s, p, m: s._set_position_target_global(m),
    "LANDING_TARGET": lambda s, p, m: s._landing_target(m),
    "PARAM_REQUEST_LIST": lambda s, p, m: s._param_request_list(p),
    "PARAM_REQUEST_READ": lambda s, p, m: s._param_read(p, m),
    "PARAM_SET": lambda s, p, m: s._param_set(p, m),
}


def _heartbeat(s: VehicleServer) -> mav.MAVLink_message:
    v = s.vehicle
    mode = next(m for m in MODES if m.name == v.mode)
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
    if v.mode in ("GUIDED", "AUTO", "RTL", "LAND", "LOITER", "BRAKE"):
        base |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
    if v.mode == "AUTO":
        base |= mav.MAV_MODE_FLAG_AUTO_ENABLED
    if v.armed:
        base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
    status = mav.MAV_STATE_ACTIVE if v.armed else mav.MAV_STATE_STANDBY
    return mav.MAVLink_heartbeat_message(
        mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode.number, status, 3
    )


_SENSORS = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_GPS
    | mav.MAV_SYS_STATUS_SENSOR_BATTERY
)


def _sys_status(s: VehicleServer) -> mav.MAVLink_message:
    b = s.vehicle.battery
    gps_ok = s.vehicle.gps_position().fix_type >= 3
    health = _SENSORS if gps_ok else _SENSORS & ~mav.MAV_SYS_STATUS_SENSOR_GPS
    return mav.MAVLink_sys_status_message(
        _SENSORS,
        _SENSORS,
        health,
        100,
        int(b.voltage_v * 1000),
        int(b.current_a * 100),
        round(b.remaining_pct),
        0,
        0,
        0,
        0,
        0,
        0,
    )


def _gps_raw(s: VehicleServer) -> mav.MAVLink_message:
    f = s.vehicle.gps_position()
    vel = s.vehicle.true_velocity_enu_mps()
    cog = math.degrees(math.atan2(vel[0], vel[1])) % 360.0
    return mav.MAVLink_gps_raw_int_message(
        int(s.vehicle.t_s * 1e6),
        f.fix_type,
        round(f.lat * 1e7),
        round(f.lon * 1e7),
        round(f.alt_m * 1000),
        int(max(s.vehicle.params.gps_error_m, 0.01) * 100),
        150,
        int(math.hypot(vel[0], vel[1]) * 100),
        int(cog * 100),
        f.satellites,
    )


def _global_position(s: VehicleServer) -> mav.MAVLink_message:
    v = s.vehicle
    f = v.gps_position()
    vel = v.true_velocity_enu_mps()
    hdg = (90.0 - math.degrees(v.attitude.yaw_rad)) % 360.0
    return mav.MAVLink_global_position_int_message(
        s.time_boot_ms(),
        round(f.lat * 1e7),
        round(f.lon * 1e7),
        round(f.alt_m * 1000),
        round(f.alt_m * 1000),
        round(vel[1] * 100),
        round(vel[0] * 100),
        round(-vel[2] * 100),
        round(hdg * 100) % 36000,
    )


def _attitude(s: VehicleServer) -> mav.MAVLink_message:
    a = s.vehicle.attitude
    yaw_ned = math.remainder(math.pi / 2 - a.yaw_rad, 2 * math.pi)
    return mav.MAVLink_attitude_message(
        s.time_boot_ms(), a.roll_rad, a.pitch_rad, yaw_ned, 0.0, 0.0, 0.0
    )


def _battery(s: VehicleServer) -> mav.MAVLink_message:
    b = s.vehicle.battery
    cells = s.vehicle.params.cells
    mv = int(b.voltage_v / cells * 1000)
    voltages = [mv] * cells + [65535] * (10 - cells)
    used_mah = int(b.used_wh / (3.7 * cells) * 1000)
    state = mav.MAV_BATTERY_CHARGE_STATE_CHARGING if b.charging else mav.MAV_BATTERY_CHARGE_STATE_OK
    if not b.charging and b.remaining_pct < s.vehicle.params.fs_batt_low_pct:
        state = mav.MAV_BATTERY_CHARGE_STATE_LOW
    return mav.MAVLink_battery_status_message(
        0,
        mav.MAV_BATTERY_FUNCTION_ALL,
        mav.MAV_BATTERY_TYPE_LIPO,
        32767,
        voltages,
        int(b.current_a * 100),
        used_mah,
        int(b.used_wh * 36),
        round(b.remaining_pct),
        0,
        state,
    )


def _extended_sys_state(s: VehicleServer) -> mav.MAVLink_message:
    v = s.vehicle
    if v.on_ground:
        landed = mav.MAV_LANDED_STATE_ON_GROUND
    elif v.mode == "LAND" or (v.mode == "RTL" and v.true_velocity_enu_mps()[2] < -0.2):
        landed = mav.MAV_LANDED_STATE_LANDING
    else:
        landed = mav.MAV_LANDED_STATE_IN_AIR
    return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, landed)


def _mission_current(s: VehicleServer) -> mav.MAVLink_message:
    v = s.vehicle
    return mav.MAVLink_mission_current_message(v.mission_current, len(v.mission_items))


def _home(s: VehicleServer) -> mav.MAVLink_message:
    lon, lat = s.vehicle.home_lonlat
    return mav.MAVLink_home_position_message(
        round(lat * 1e7), round(lon * 1e7), 0, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0
    )


def _vfr_hud(s: VehicleServer) -> mav.MAVLink_message:
    v = s.vehicle
    vel = v.true_velocity_enu_mps()
    hdg = int((90.0 - math.degrees(v.attitude.yaw_rad)) % 360.0)
    gs = float(math.hypot(vel[0], vel[1]))
    thr = 50 if v.armed and not v.on_ground else 0
    alt = float(v.true_position_enu_m()[2])
    return mav.MAVLink_vfr_hud_message(gs, gs, hdg, thr, alt, float(vel[2]))


def _system_time(s: VehicleServer) -> mav.MAVLink_message:
    return mav.MAVLink_system_time_message(int(s.vehicle.t_s * 1e6), s.time_boot_ms())


def _autopilot_version(s: VehicleServer) -> mav.MAVLink_message:
    # flight_sw_version: major.minor.patch.type as bytes (4.5.0 official = 0xFF).
    sw = (4 << 24) | (5 << 16) | (0 << 8) | 0xFF
    return mav.MAVLink_autopilot_version_message(
        CAPABILITIES, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, s.vehicle.sysid
    )


_TELEMETRY: dict[str, Callable[[VehicleServer], mav.MAVLink_message]] = {
    "HEARTBEAT": _heartbeat,
    "SYS_STATUS": _sys_status,
    "GPS_RAW_INT": _gps_raw,
    "GLOBAL_POSITION_INT": _global_position,
    "ATTITUDE": _attitude,
    "BATTERY_STATUS": _battery,
    "EXTENDED_SYS_STATE": _extended_sys_state,
    "MISSION_CURRENT": _mission_current,
    "HOME_POSITION": _home,
    "VFR_HUD": _vfr_hud,
    "SYSTEM_TIME": _system_time,
    "AUTOPILOT_VERSION": _autopilot_version,
}


class SimRunner:
    """Drives vehicle servers from one background thread over their shared clock.

    Parameters
    ----------
    servers : sequence of VehicleServer
        They must share ``clock``.
    clock : SimClock
        An accelerated clock (a manual one would never move).
    """

    def __init__(self, servers: Sequence[VehicleServer], clock: SimClock) -> None:
        if clock.manual:
            raise ParamError("the vehicle runner needs an accelerated clock, got a manual one")
        if any(s.clock is not clock for s in servers):
            raise ParamError("every vehicle server of a runner must share the runner's clock")
        self.servers = list(servers)
        self.clock = clock
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="skyquery-vehicle-sim", daemon=True)
        self.error: BaseException | None = None

    def start(self) -> SimRunner:
        """Start the thread; returns ``self``."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close the servers."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        for s in self.servers:
            s.close()

    def __enter__(self) -> SimRunner:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def run_forever(self) -> None:
        """Run in the calling thread until interrupted (the ``vehicle-sim`` command)."""
        try:
            self._loop()
        finally:
            for s in self.servers:
                s.close()

    def _loop(self) -> None:
        sel = selectors.DefaultSelector()
        registered: set[socket.socket] = set()
        try:
            while not self._stop.is_set():
                for s in self.servers:
                    s.poll()
                socks = {k for s in self.servers for k in s.sockets()}
                for k in registered - socks:
                    sel.unregister(k)
                for k in socks - registered:
                    sel.register(k, selectors.EVENT_READ)
                registered = socks
                due = min(s.next_due_s() for s in self.servers) - self.clock.now_s()
                # Physics stays smooth (at most 20 ms of simulated time between steps),
                # and messages go out on time.
                wait = min(self.clock.real_s(min(max(due, 0.0), 0.02)), 0.01)
                if registered:
                    sel.select(timeout=wait)
                else:
                    time.sleep(wait)
        except BaseException as e:
            self.error = e
            raise
        finally:
            sel.close()


def run_vehicle_sim(
    *,
    instance: int,
    home: str,
    speedup: float = 1.0,
    seed: int = 0,
    gps_error_m: float = 1.5,
    wind: str = "0,0",
    gust_mps: float = 0.0,
    battery_pct: float = 100.0,
    gcs_host: str = "127.0.0.1",
    minutes: float | None = None,
    announce: Callable[[str], None] = print,
) -> None:
    """``skyquery vehicle-sim``: check the options, serve one vehicle on SITL's ports, run.

    Runs until interrupted, or for ``minutes`` of wall time. Every option is checked before
    a socket is opened.
    """
    from skyquery.fleet.physics import VehicleParams, WindParams
    from skyquery.fleet.routefile import parse_lonlat

    tcp_port, udp_port = sitl_ports(instance)
    lon, lat = parse_lonlat(home, "--home")
    try:
        we, wn = (float(x) for x in wind.split(","))
    except ValueError:
        raise ParamError(f"expected --wind as EAST,NORTH in m/s, got {wind!r}") from None
    if not (0 <= seed < 2**31):
        raise ParamError(f"expected --seed in [0, 2**31), got {seed}")
    if minutes is not None and not (math.isfinite(minutes) and minutes > 0):
        raise ParamError(f"expected --minutes > 0, got {minutes!r}")
    clock = SimClock(speedup)
    w = WindParams(we, wn, gust_mps)
    v = SimVehicle(
        lon,
        lat,
        seed=seed,
        params=VehicleParams(gps_error_m=gps_error_m),
        wind=w,
        start_s=clock.now_s(),
        battery_pct=battery_pct,
        sysid=instance + 1,
    )
    v.add_charger(lon, lat, radius_m=1.5)
    srv = VehicleServer(v, clock, tcp_port=tcp_port, udp_out=(gcs_host, udp_port))
    announce(
        f"vehicle-sim {instance}: sysid {v.sysid}, TCP 127.0.0.1:{srv.tcp_port}, UDP to "
        f"{gcs_host}:{udp_port}, home {lon:.7f},{lat:.7f}, speed-up {speedup:g}"
    )
    runner = SimRunner([srv], clock)
    if minutes is None:
        runner.run_forever()
        return
    runner.start()
    try:
        time.sleep(minutes * 60.0)
    finally:
        runner.stop()
