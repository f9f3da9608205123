"""The vehicle side of the MAVLink mission protocol, for the simulated vehicle.

Upload (ground station -> vehicle)::

    GCS: MISSION_COUNT(n)
    VEH: MISSION_REQUEST_INT(0)      GCS: MISSION_ITEM_INT(0)
    ...                              (a missing item is asked for again every
    VEH: MISSION_REQUEST_INT(n-1)     ``RETRY_S``; after ``UPLOAD_TIMEOUT_S`` the upload
    GCS: MISSION_ITEM_INT(n-1)        is cancelled, as ArduPilot does)
    VEH: MISSION_ACK(ACCEPTED or the reason: UNSUPPORTED, UNSUPPORTED_FRAME, INVALID_...)

Download is the mirror (MISSION_REQUEST_LIST, MISSION_COUNT, MISSION_REQUEST_INT or the
legacy MISSION_REQUEST, MISSION_ITEM_INT, MISSION_ACK). MISSION_CLEAR_ALL and
MISSION_SET_CURRENT are answered too. Only ``MAV_MISSION_TYPE_MISSION`` is stored; a fence
or rally upload is refused with MAV_MISSION_UNSUPPORTED. Item 0 is home, as in ArduPilot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

from skyquery.fleet.clock import Deadline, SimClock
from skyquery.fleet.mavlink_env import mav
from skyquery.fleet.physics import SUPPORTED_COMMANDS, NavItem, SimVehicle, VehicleRejectedError


class MissionHost(Protocol):
    """What :class:`MissionServer` uses of the server it answers for
    (:class:`~skyquery.fleet.vehicle_sim.VehicleServer`), so that neither module imports the
    other's class."""

    vehicle: SimVehicle
    clock: SimClock

    def send(self, msg: Any, peer: Any = None) -> None: ...

    def statustext(self, text: str, severity: int = ...) -> None: ...

    def telemetry(self, name: str) -> Any: ...


#: Simulated seconds before a missing item is requested again, and before an upload is dropped.
RETRY_S = 1.0
UPLOAD_TIMEOUT_S = 8.0
#: Frames a mission item may use (global frames: altitude above home or above sea level,
#: the same here since home is at height 0; MISSION for DO_ commands).
FRAMES = (
    mav.MAV_FRAME_GLOBAL,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mav.MAV_FRAME_GLOBAL_INT,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mav.MAV_FRAME_MISSION,
)


@dataclass
class _Upload:
    peer: Any
    count: int
    sysid: int
    compid: int
    items: list[NavItem] = field(default_factory=list)
    resend: Deadline | None = None
    give_up: Deadline | None = None


class MissionServer:
    """The mission protocol state of one :class:`~skyquery.fleet.vehicle_sim.VehicleServer`."""

    def __init__(self, server: MissionHost) -> None:
        self._srv = server
        self._up: _Upload | None = None

    def handle(self, peer: Any, m: Any) -> None:
        """Answer one MISSION_* message."""
        t = m.get_type()
        if t == "MISSION_COUNT":
            self._count(peer, m)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._item(peer, m)
        elif t == "MISSION_REQUEST_LIST":
            n = len(self._srv.vehicle.mission_items)
            self._send(peer, mav.MAVLink_mission_count_message(*self._to(m), n, 0))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._download_item(peer, m)
        elif t == "MISSION_CLEAR_ALL":
            try:
                self._srv.vehicle.clear_mission()
                self._ack(peer, m, mav.MAV_MISSION_ACCEPTED)
            except VehicleRejectedError as e:
                self._srv.statustext(str(e), mav.MAV_SEVERITY_WARNING)
                self._ack(peer, m, mav.MAV_MISSION_DENIED)
        elif t == "MISSION_SET_CURRENT":
            try:
                self._srv.vehicle.set_mission_current(int(m.seq))
            except VehicleRejectedError as e:
                self._srv.statustext(str(e), mav.MAV_SEVERITY_WARNING)
            self._srv.send(self._srv.telemetry("MISSION_CURRENT"))

    def poll(self) -> None:
        """Ask again for a missing item, or drop an upload that went quiet."""
        up = self._up
        if up is None:
            return
        if up.give_up is not None and up.give_up.expired():
            self._srv.statustext("Mission upload timed out", mav.MAV_SEVERITY_WARNING)
            self._send(
                up.peer,
                mav.MAVLink_mission_ack_message(
                    up.sysid, up.compid, mav.MAV_MISSION_OPERATION_CANCELLED, 0
                ),
            )
            self._up = None
        elif up.resend is not None and up.resend.expired():
            self._request(up)

    def _count(self, peer: Any, m: Any) -> None:
        if getattr(m, "mission_type", 0) != mav.MAV_MISSION_TYPE_MISSION:
            self._ack(peer, m, mav.MAV_MISSION_UNSUPPORTED)
            return
        if m.count == 0:
            self._up = None
            try:
                self._srv.vehicle.clear_mission()
                self._ack(peer, m, mav.MAV_MISSION_ACCEPTED)
            except VehicleRejectedError:
                self._ack(peer, m, mav.MAV_MISSION_DENIED)
            return
        if m.count > 700:  # ArduPilot's storage holds about 700 items on a typical board
            self._ack(peer, m, mav.MAV_MISSION_NO_SPACE)
            return
        self._up = _Upload(peer, int(m.count), m.get_srcSystem(), m.get_srcComponent())
        self._up.give_up = self._srv.clock.deadline(UPLOAD_TIMEOUT_S)
        self._request(self._up)

    def _request(self, up: _Upload) -> None:
        up.resend = self._srv.clock.deadline(RETRY_S)
        seq = len(up.items)
        self._send(up.peer, mav.MAVLink_mission_request_int_message(up.sysid, up.compid, seq, 0))

    def _item(self, peer: Any, m: Any) -> None:
        up = self._up
        if up is None:
            return  # a late duplicate after the upload finished
        if int(m.seq) != len(up.items):
            self._request(up)  # out of order: ask for the one we need
            return
        up.give_up = self._srv.clock.deadline(UPLOAD_TIMEOUT_S)
        item = _decode(m)
        if isinstance(item, int):  # the MAV_MISSION_RESULT that refuses it
            self._up = None
            self._ack(peer, m, item)
            return
        up.items.append(item)
        if len(up.items) < up.count:
            self._request(up)
            return
        self._up = None
        try:
            self._srv.vehicle.upload_mission(up.items)
        except VehicleRejectedError as e:
            self._srv.statustext(str(e), mav.MAV_SEVERITY_WARNING)
            self._ack(peer, m, mav.MAV_MISSION_DENIED)
            return
        self._srv.statustext(f"Mission: {up.count - 1} items received")
        self._ack(peer, m, mav.MAV_MISSION_ACCEPTED)

    def _download_item(self, peer: Any, m: Any) -> None:
        items = self._srv.vehicle.mission_items
        seq = int(m.seq)
        if not (0 <= seq < len(items)):
            self._ack(peer, m, mav.MAV_MISSION_INVALID_SEQUENCE)
            return
        it = items[seq]
        frame = (
            mav.MAV_FRAME_MISSION
            if it.command not in (16, 20, 21, 22)
            else mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        )
        cur = int(seq == self._srv.vehicle.mission_current)
        msg = mav.MAVLink_mission_item_int_message(
            *self._to(m),
            seq,
            frame,
            it.command,
            cur,
            1,
            it.param1,
            it.param2,
            0.0,
            0.0,
            round(it.lat * 1e7),
            round(it.lon * 1e7),
            it.alt_m,
            0,
        )
        self._send(peer, msg)

    def _to(self, m: Any) -> tuple[int, int]:
        return m.get_srcSystem(), m.get_srcComponent()

    def _ack(self, peer: Any, m: Any, kind: int) -> None:
        self._send(peer, mav.MAVLink_mission_ack_message(*self._to(m), kind, 0))

    def _send(self, peer: Any, msg: Any) -> None:
        self._srv.send(msg, peer)


def _decode(m: Any) -> NavItem | int:
    """A MISSION_ITEM(_INT) as a :class:`NavItem`, or the MAV_MISSION_RESULT refusing it."""
    if int(m.command) not in SUPPORTED_COMMANDS:
        return mav.MAV_MISSION_UNSUPPORTED
    if int(m.frame) not in FRAMES:
        return mav.MAV_MISSION_UNSUPPORTED_FRAME
    scale = 1e7 if m.get_type() == "MISSION_ITEM_INT" else 1.0
    lat, lon = float(m.x) / scale, float(m.y) / scale
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        return mav.MAV_MISSION_INVALID_PARAM5_X
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        return mav.MAV_MISSION_INVALID_PARAM6_Y
    if not math.isfinite(float(m.z)):
        return mav.MAV_MISSION_INVALID_PARAM7
    return NavItem(int(m.command), lon, lat, float(m.z), float(m.param1), float(m.param2))
