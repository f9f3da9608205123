"""The controller's MAVLink link to one vehicle (ArduCopter, PX4 in its ArduPilot-compatible
commands, or the simulator), over pymavlink's ``mavutil``.

Connection strings are mavutil's, as ground stations write them:

==========================  ==========================================================
``udp:127.0.0.1:14550``     listen there for the vehicle (SITL and MAVProxy send to
                            14550 + 10 i; PX4 SITL's ground-station link is 14550 too)
``udpout:10.0.0.5:14550``   send first, to a vehicle or companion that listens
``tcp:127.0.0.1:5760``      connect to SITL's TCP port (5760 + 10 i)
``/dev/ttyUSB0,57600``      a serial telemetry radio or USB port, at a baud rate
``serial:/dev/ttyACM0:115200``  the same, written out
==========================  ==========================================================

What the link does, every wait in simulated seconds of its :class:`~skyquery.fleet.clock.
SimClock` (a real-time clock, ``SimClock(1.0)``, for a real vehicle):

* **Heartbeats both ways**: a thread sends ours (MAV_TYPE_GCS) once a (simulated) second;
  :meth:`MavLink.pump` records the vehicle's; :attr:`MavLink.link_age_s` is the time since
  the vehicle was last heard.
* **Commands**: COMMAND_LONG with the COMMAND_ACK checked, resent ``command_retries``
  times; a DENIED or FAILED ack raises :class:`CommandRejectedError` with the vehicle's
  last STATUSTEXT as the reason.
* **Modes**: ArduCopter's ``custom_mode`` numbers (:mod:`skyquery.fleet.modes`) through
  MAV_CMD_DO_SET_MODE, confirmed by the next HEARTBEAT.
* **The mission protocol**: MISSION_COUNT, then the vehicle's MISSION_REQUEST_INT answered
  with MISSION_ITEM_INT, up to MISSION_ACK; a stalled upload is restarted up to
  ``mission_retries`` times, then :class:`MissionUploadError`.
* **Telemetry**: GLOBAL_POSITION_INT, ATTITUDE, BATTERY_STATUS (also HEARTBEAT,
  EXTENDED_SYS_STATE, MISSION_CURRENT, MISSION_ITEM_REACHED, HOME_POSITION, STATUSTEXT)
  kept as one :class:`VehicleStatus`.
* **Guided control and precision landing**: SET_POSITION_TARGET_GLOBAL_INT (go to),
  SET_POSITION_TARGET_LOCAL_NED (velocities), LANDING_TARGET (the pad's angles).
"""

from __future__ import annotations

import contextlib
import math
import select
import socket
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from functools import partial
from typing import Any

from skyquery.errors import ParamError, SkyQueryError
from skyquery.fleet.clock import MIN_TIMEOUT_WALL_S, SimClock
from skyquery.fleet.mavlink_env import mav, mavutil
from skyquery.fleet.modes import mode_by_name, mode_by_number
from skyquery.fleet.physics import CMD_DO_CHANGE_SPEED, NavItem

#: Connection-string prefixes the link accepts (mavutil's).
SCHEMES = ("udp:", "udpin:", "udpout:", "tcp:", "serial:")


class LinkError(SkyQueryError, ConnectionError):
    """The vehicle cannot be reached, or stopped answering."""


class CommandRejectedError(SkyQueryError, RuntimeError):
    """The vehicle refused a command (COMMAND_ACK DENIED/FAILED/UNSUPPORTED)."""


class MissionUploadError(SkyQueryError, RuntimeError):
    """A mission upload failed after its retries."""


@dataclass(frozen=True)
class LinkParams:
    """Timeouts (simulated seconds) and retries of the link.

    Parameters
    ----------
    connect_timeout_s : float
        Wait for the first HEARTBEAT.
    command_timeout_s : float
        Wait for a COMMAND_ACK before resending.
    command_retries : int
        Resends of a command.
    item_timeout_s : float
        Wait for the vehicle's next MISSION_REQUEST_INT (or ACK) before restarting.
    mission_retries : int
        Restarts of a mission upload.
    heartbeat_period_s : float
        Our heartbeat period.
    """

    connect_timeout_s: float = 30.0
    command_timeout_s: float = 1.5
    command_retries: int = 3
    item_timeout_s: float = 2.0
    mission_retries: int = 3
    heartbeat_period_s: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = float(getattr(self, f.name))
            low_ok = v >= 0 if f.name.endswith("retries") else v > 0
            if not (math.isfinite(v) and low_ok):
                raise ParamError(f"link {f.name} must be a finite number > 0, got {v!r}")


@dataclass
class VehicleStatus:
    """The vehicle as the link last heard it (NaN or None where nothing came yet).

    Times are simulated Unix seconds on the link's clock (when the message arrived).
    ``yaw_deg`` is MAVLink's heading, clockwise from north; ``alt_m`` is above home.
    """

    t_s: float = math.nan
    lon: float = math.nan
    lat: float = math.nan
    alt_m: float = math.nan
    vn_mps: float = 0.0
    ve_mps: float = 0.0
    vd_mps: float = 0.0
    yaw_deg: float = math.nan
    roll_rad: float = math.nan
    pitch_rad: float = math.nan
    battery_pct: float = math.nan
    voltage_v: float = math.nan
    mode: str = ""
    armed: bool = False
    landed_state: int = 0
    mission_seq: int = -1
    reached: list[int] = field(default_factory=list)
    home_lonlat: tuple[float, float] | None = None
    gps_fix_type: int = 0
    heartbeat_t_s: float = -math.inf
    boot_unix_s: float | None = None
    texts: list[str] = field(default_factory=list)

    def vehicle_time_s(self, time_boot_ms: int) -> float | None:
        """A message's ``time_boot_ms`` as Unix seconds on the vehicle's clock (from
        SYSTEM_TIME), or None before the first SYSTEM_TIME."""
        if self.boot_unix_s is None:
            return None
        return self.boot_unix_s + time_boot_ms / 1000.0

    @property
    def on_ground(self) -> bool:
        """EXTENDED_SYS_STATE says ON_GROUND (or, without it, disarmed)."""
        if self.landed_state:
            return bool(self.landed_state == mav.MAV_LANDED_STATE_ON_GROUND)
        return not self.armed


def check_url(url: str) -> str:
    """``url`` when it is a connection string the link understands, else :class:`ParamError`."""
    u = url.strip()
    if u.startswith(SCHEMES):
        rest = u.split(":", 1)[1]
        if u.startswith("serial:"):
            ok = bool(rest.rsplit(":", 1)[0])
        else:
            host, _, port = rest.rpartition(":")
            ok = bool(host) and port.isdigit() and 0 < int(port) < 65536
        if ok:
            return u
    elif u.startswith("/dev/") or u.upper().startswith("COM"):
        return u
    raise ParamError(
        "expected a connection string like udp:127.0.0.1:14550, tcp:127.0.0.1:5760 or "
        f"/dev/ttyUSB0,57600, got {url!r}"
    )


def _open(url: str, source_system: int) -> Any:
    """The mavutil connection for ``url`` (retries=0: fail fast on a refused TCP port)."""
    u = check_url(url)
    if u.startswith("serial:"):
        dev, _, baud = u[len("serial:") :].rpartition(":")
        if not baud.isdigit():
            dev, baud = u[len("serial:") :], "57600"
        return mavutil.mavlink_connection(dev, baud=int(baud), source_system=source_system)
    if u.startswith("/dev/") or u.upper().startswith("COM"):
        dev, _, baud = u.partition(",")
        return mavutil.mavlink_connection(
            dev, baud=int(baud) if baud.isdigit() else 57600, source_system=source_system
        )
    return mavutil.mavlink_connection(u, source_system=source_system, retries=0)


class MavLink:
    """A MAVLink connection to one vehicle (see the module docstring).

    Use :meth:`connect`, which waits for the vehicle's first heartbeat.
    """

    def __init__(
        self, conn: Any, url: str, clock: SimClock, params: LinkParams | None = None
    ) -> None:
        self._conn = conn
        self.url = url
        self.clock = clock
        self.params = params or LinkParams()
        self.status = VehicleStatus()
        self.target_system = 0
        self.target_component = 0
        self._heard_s = -math.inf
        self._heard_wall = -math.inf
        self._acks: dict[int, Any] = {}
        self._mission_msgs: list[Any] = []
        self.listeners: list[Callable[[Any], None]] = []
        # Heartbeats go out from their own thread, so that a controller busy with a
        # camera frame never looks like a lost ground station to the vehicle.
        self._send_lock = threading.Lock()
        self._closed = threading.Event()
        self._hb_thread = threading.Thread(target=self._heartbeats, daemon=True)
        self._hb_thread.start()

    @classmethod
    def connect(
        cls,
        url: str,
        clock: SimClock,
        params: LinkParams | None = None,
        *,
        source_system: int = 255,
        target_system: int = 0,
    ) -> MavLink:
        """Open ``url`` and wait for a vehicle's HEARTBEAT (``target_system`` 0: any vehicle).

        Raises :class:`LinkError` when nothing answers within ``connect_timeout_s``.
        """
        p = params or LinkParams()
        try:
            conn = _open(url, source_system)
        except OSError as e:
            raise LinkError(f"cannot open {url}: {e.strerror or e}") from e
        link = cls(conn, url, clock, p)
        deadline = clock.deadline(p.connect_timeout_s)
        while not deadline.expired():
            link.pump(0.05)
            if link.target_system and (target_system in (0, link.target_system)):
                return link
        link.close()
        raise LinkError(
            f"no heartbeat from a vehicle on {url} within {p.connect_timeout_s:g} s "
            "(is it running, and is this the port it sends to?)"
        )

    def _heartbeats(self) -> None:
        while not self._closed.is_set():
            with contextlib.suppress(LinkError):
                self._send(
                    lambda m: m.heartbeat_send(
                        mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE
                    )
                )
            period = self.clock.real_s(self.params.heartbeat_period_s)
            self._closed.wait(min(max(period, 0.02), 1.0) if not self.clock.manual else 0.05)

    def close(self) -> None:
        """Stop the heartbeats and close the connection."""
        self._closed.set()
        with contextlib.suppress(OSError, AttributeError):
            self._conn.close()

    # ------------------------------------------------------------------ receiving

    @property
    def link_age_s(self) -> float:
        """Simulated seconds since anything was heard from the vehicle."""
        return self.clock.now_s() - self._heard_s

    def silent_for(self, timeout_s: float) -> bool:
        """Whether nothing was heard for ``timeout_s`` simulated seconds and for at least
        :data:`~skyquery.fleet.clock.MIN_TIMEOUT_WALL_S` of wall time (a busy machine
        delays messages; that is not a lost link)."""
        floor = 0.0 if self.clock.manual else MIN_TIMEOUT_WALL_S
        return self.link_age_s > timeout_s and time.monotonic() - self._heard_wall > floor

    def pump(self, wait_real_s: float = 0.0) -> int:
        """Read every message that has arrived (our heartbeats have their own thread).

        Blocks up to ``wait_real_s`` wall seconds for the first message. Returns how many
        were read.
        """
        port = getattr(self._conn, "port", None)
        if isinstance(port, socket.socket):
            return self._pump_socket(port, wait_real_s)
        n = 0
        block = wait_real_s > 0
        while True:
            try:
                m = self._conn.recv_match(blocking=block, timeout=wait_real_s if block else None)
            except OSError as e:
                raise LinkError(f"the link {self.url} failed: {e.strerror or e}") from e
            if m is None:
                return n
            block = False
            self._absorb(m)
            n += 1

    def _pump_socket(self, port: socket.socket, wait_real_s: float) -> int:
        """Read a TCP or UDP socket in whole chunks and parse them at once: mavutil's own
        reader asks the socket for a few bytes at a time, which cannot keep up with
        several vehicles streaming at 10 Hz on an accelerated clock."""
        if wait_real_s > 0:
            select.select([port], [], [], wait_real_s)
        n = 0
        while True:
            try:
                data, addr = port.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return n
            except OSError as e:
                if isinstance(e, ConnectionRefusedError):
                    return n  # UDP: an ICMP error from an earlier send
                raise LinkError(f"the link {self.url} failed: {e.strerror or e}") from e
            if not data:
                raise LinkError(f"the vehicle closed the link {self.url}")
            if getattr(self._conn, "udp_server", False) and addr is not None:
                # Where replies go: mavutil's udpin sends to every client it has heard.
                self._conn.clients.add(addr)
                self._conn.clients_last_alive[addr] = time.time()
            try:
                msgs = self._conn.mav.parse_buffer(data) or []
            except mav.MAVError:
                continue
            for m in msgs:
                self._absorb(m)
                n += 1

    def _absorb(self, m: Any) -> None:
        t = m.get_type()
        if t == "BAD_DATA":
            return
        src = m.get_srcSystem()
        if t == "HEARTBEAT":
            if m.type == mav.MAV_TYPE_GCS or m.autopilot == mav.MAV_AUTOPILOT_INVALID:
                return  # another ground station
            if not self.target_system:
                self.target_system, self.target_component = src, m.get_srcComponent()
        if self.target_system and src != self.target_system:
            return
        now = self.clock.now_s()
        self._heard_s = now
        self._heard_wall = time.monotonic()
        s = self.status
        if t == "HEARTBEAT":
            mode = mode_by_number(m.custom_mode)
            s.mode = mode.name if mode else f"MODE{m.custom_mode}"
            s.armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            s.heartbeat_t_s = now
        elif t == "GLOBAL_POSITION_INT":
            vt = s.vehicle_time_s(m.time_boot_ms)
            s.t_s = now if vt is None else vt
            s.lat, s.lon = m.lat / 1e7, m.lon / 1e7
            s.alt_m = m.relative_alt / 1000.0
            s.vn_mps, s.ve_mps, s.vd_mps = m.vx / 100.0, m.vy / 100.0, m.vz / 100.0
            if m.hdg != 65535:
                s.yaw_deg = m.hdg / 100.0
        elif t == "ATTITUDE":
            s.roll_rad, s.pitch_rad = m.roll, m.pitch
            s.yaw_deg = math.degrees(m.yaw) % 360.0
        elif t == "BATTERY_STATUS":
            if m.battery_remaining >= 0:
                s.battery_pct = float(m.battery_remaining)
            cells = [v for v in m.voltages if v != 65535]
            s.voltage_v = sum(cells) / 1000.0 if cells else math.nan
        elif t == "EXTENDED_SYS_STATE":
            s.landed_state = m.landed_state
        elif t == "MISSION_CURRENT":
            s.mission_seq = m.seq
        elif t == "MISSION_ITEM_REACHED":
            if not s.reached or s.reached[-1] != m.seq:
                s.reached.append(m.seq)
        elif t == "SYSTEM_TIME":
            if m.time_unix_usec > 0:
                s.boot_unix_s = m.time_unix_usec / 1e6 - m.time_boot_ms / 1000.0
        elif t == "GPS_RAW_INT":
            s.gps_fix_type = m.fix_type
        elif t == "HOME_POSITION":
            s.home_lonlat = (m.longitude / 1e7, m.latitude / 1e7)
        elif t == "STATUSTEXT":
            s.texts.append(m.text)
            del s.texts[:-50]
        elif t == "COMMAND_ACK":
            self._acks[m.command] = m
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"):
            self._mission_msgs.append(m)
        for f in self.listeners:
            f(m)

    def wait(self, predicate: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Pump until ``predicate()`` holds; :class:`LinkError` naming ``what`` on timeout."""
        deadline = self.clock.deadline(timeout_s)
        while not predicate():
            if deadline.expired():
                raise LinkError(f"timed out after {timeout_s:g} s waiting for {what}")
            self.pump(min(deadline.remaining_real_s(), 0.05))

    # ------------------------------------------------------------------ sending

    def _send(self, f: Callable[[Any], None]) -> None:
        try:
            with self._send_lock:
                f(self._conn.mav)
        except OSError as e:
            raise LinkError(f"cannot send on {self.url}: {e.strerror or e}") from e

    def command(self, command: int, *params: float, confirm: bool = True) -> None:
        """COMMAND_LONG ``command`` with up to 7 params, resent until a COMMAND_ACK comes.

        Raises :class:`CommandRejectedError` when the vehicle refuses it and
        :class:`LinkError` when no ack comes after the retries.
        """
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        name = mav.enums["MAV_CMD"][command].name if command in mav.enums["MAV_CMD"] else command
        for attempt in range(self.params.command_retries + 1):
            self._acks.pop(command, None)
            n_texts = len(self.status.texts)
            # MAVLink's "confirmation" field counts the resends.
            self._send(partial(self._command_long, command, attempt, p))
            if not confirm:
                return
            deadline = self.clock.deadline(self.params.command_timeout_s)
            while command not in self._acks and not deadline.expired():
                self.pump(min(deadline.remaining_real_s(), 0.05))
            ack = self._acks.get(command)
            if ack is None:
                continue
            if ack.result in (mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_IN_PROGRESS):
                return
            result = mav.enums["MAV_RESULT"][ack.result].name
            texts = self.status.texts[n_texts:]
            reason = f": {texts[-1]}" if texts else ""
            raise CommandRejectedError(f"the vehicle refused {name} ({result}){reason}")
        raise LinkError(
            f"no COMMAND_ACK for {name} from {self.url} after "
            f"{self.params.command_retries + 1} tries"
        )

    def _command_long(self, command: int, confirmation: int, p: list[float], m: Any) -> None:
        m.command_long_send(self.target_system, self.target_component, command, confirmation, *p)

    def set_mode(self, name: str) -> None:
        """Switch to ArduCopter mode ``name`` and wait for the HEARTBEAT that shows it."""
        m = mode_by_name(name)
        self.command(
            mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, float(m.number)
        )
        self.wait(lambda: self.status.mode == m.name, self.params.command_timeout_s * 3, m.name)

    def arm(self) -> None:
        """Arm (pre-arm checks on the vehicle) and wait until the HEARTBEAT says armed."""
        self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        self.wait(lambda: self.status.armed, self.params.command_timeout_s * 3, "armed")

    def disarm(self) -> None:
        """Disarm (refused by the vehicle in the air)."""
        self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)

    def takeoff(self, alt_m: float) -> None:
        """MAV_CMD_NAV_TAKEOFF to ``alt_m`` above home (GUIDED, armed)."""
        self.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, float(alt_m))

    def rtl(self) -> None:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH."""
        self.command(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH)

    def land(self) -> None:
        """MAV_CMD_NAV_LAND here."""
        self.command(mav.MAV_CMD_NAV_LAND)

    def mission_start(self) -> None:
        """MAV_CMD_MISSION_START (ArduCopter switches to AUTO)."""
        self.command(mav.MAV_CMD_MISSION_START, 0, 0)

    def goto(self, lon: float, lat: float, alt_m: float) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT: fly to a point in GUIDED (altitude above home)."""
        mask = 0b110111111000  # position only
        self._send(
            lambda m: m.set_position_target_global_int_send(
                0,
                self.target_system,
                self.target_component,
                mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                mask,
                round(lat * 1e7),
                round(lon * 1e7),
                float(alt_m),
                0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        )

    def set_velocity_enu(self, ve_mps: float, vn_mps: float, vu_mps: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED with velocities only (GUIDED), given in ENU."""
        mask = 0b110111000111  # velocity only
        self._send(
            lambda m: m.set_position_target_local_ned_send(
                0,
                self.target_system,
                self.target_component,
                mav.MAV_FRAME_LOCAL_NED,
                mask,
                0,
                0,
                0,
                float(vn_mps),
                float(ve_mps),
                float(-vu_mps),
                0,
                0,
                0,
                0,
                0,
            )
        )

    def landing_target(self, angle_x_rad: float, angle_y_rad: float, distance_m: float) -> None:
        """LANDING_TARGET: the pad's angular offset in the camera (ArduPilot's convention:
        ``angle_x`` towards the body's right, ``angle_y`` towards its tail)."""
        t_us = int(self.clock.now_s() * 1e6)
        self._send(
            lambda m: m.landing_target_send(
                t_us, 0, mav.MAV_FRAME_BODY_FRD, angle_x_rad, angle_y_rad, distance_m, 0.0, 0.0
            )
        )

    # ------------------------------------------------------------------ missions

    def upload_mission(self, items: Sequence[NavItem]) -> int:
        """Upload ``items`` (item 0 is home) by the mission protocol; returns the attempts.

        A stalled exchange (no request or ack within ``item_timeout_s``) starts over, up
        to ``mission_retries`` times; a refusal (MISSION_ACK other than ACCEPTED) is
        final. Raises :class:`MissionUploadError`.
        """
        if not items:
            raise ParamError("expected at least one mission item (home), got none")
        last = "no answer"
        for attempt in range(1, self.params.mission_retries + 2):
            self._mission_msgs.clear()
            self._send(
                lambda m: m.mission_count_send(
                    self.target_system,
                    self.target_component,
                    len(items),
                    mav.MAV_MISSION_TYPE_MISSION,
                )
            )
            deadline = self.clock.deadline(self.params.item_timeout_s)
            while not deadline.expired():
                self.pump(min(deadline.remaining_real_s(), 0.05))
                while self._mission_msgs:
                    m = self._mission_msgs.pop(0)
                    if m.get_type() == "MISSION_ACK":
                        if m.type == mav.MAV_MISSION_ACCEPTED:
                            return attempt
                        if m.type == mav.MAV_MISSION_OPERATION_CANCELLED:
                            last = "the vehicle cancelled the upload"
                            deadline = self.clock.deadline(0.0)
                            break
                        kind = mav.enums["MAV_MISSION_RESULT"][m.type].name
                        raise MissionUploadError(f"the vehicle refused the mission: {kind}")
                    if 0 <= m.seq < len(items):
                        self._send_item(m.seq, items[m.seq])
                        deadline = self.clock.deadline(self.params.item_timeout_s)
            last = last if last != "no answer" else "the vehicle stopped answering"
        raise MissionUploadError(
            f"mission upload to {self.url} failed after {self.params.mission_retries + 1} "
            f"attempts: {last}"
        )

    def _send_item(self, seq: int, it: NavItem) -> None:
        frame = (
            mav.MAV_FRAME_MISSION
            if it.command == CMD_DO_CHANGE_SPEED
            else mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        )
        self._send(
            lambda m: m.mission_item_int_send(
                self.target_system,
                self.target_component,
                seq,
                frame,
                it.command,
                0,
                1,
                it.param1,
                it.param2,
                0.0,
                0.0,
                round(it.lat * 1e7),
                round(it.lon * 1e7),
                float(it.alt_m),
                mav.MAV_MISSION_TYPE_MISSION,
            )
        )


def sleep_pumping(link: MavLink, sim_s: float) -> None:
    """Wait ``sim_s`` simulated seconds while keeping the link pumped."""
    end = link.clock.now_s() + sim_s
    while link.clock.now_s() < end:
        link.pump(min(link.clock.real_s(end - link.clock.now_s()), 0.05))
        if link.clock.manual:
            time.sleep(0)
            break
