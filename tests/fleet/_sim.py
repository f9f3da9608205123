"""Test rigs: a simulated vehicle on loopback, a lossy UDP relay, a mission against it."""

from __future__ import annotations

import selectors
import socket
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from _plans import ANCHOR, REGION

from skyquery.fleet.clock import SimClock
from skyquery.fleet.mavlink import LinkParams, MavLink
from skyquery.fleet.mavlink_env import mav
from skyquery.fleet.mission import DroneMission, MissionParams
from skyquery.fleet.physics import SimVehicle, VehicleParams, WindParams
from skyquery.fleet.routefile import FlightPlan
from skyquery.fleet.upload import SurveyRecord, write_survey_flight
from skyquery.fleet.vehicle_sim import SimRunner, VehicleServer

SPEEDUP = 25.0
#: A fast charger, so that charging takes seconds of simulated time in tests.
TEST_VEHICLE = VehicleParams(gps_error_m=0.3, charge_power_w=5000.0)
TEST_MISSION = MissionParams(charge_check_s=30.0)


class Relay:
    """A UDP relay between a link and a vehicle that can go silent or drop message types.

    The vehicle sends to the relay's ``vehicle_port``; the relay forwards to the link at
    ``link_port`` and back. ``cut`` drops everything both ways; ``drop`` holds the
    message types (link -> vehicle) to drop and how many of each are still to drop.
    """

    def __init__(self, link_port: int) -> None:
        self.link_addr = ("127.0.0.1", link_port)
        self._from_vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._from_vehicle.bind(("127.0.0.1", 0))
        self._to_link = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._to_link.bind(("127.0.0.1", 0))
        self.vehicle_port = self._from_vehicle.getsockname()[1]
        self._vehicle_addr: tuple[str, int] | None = None
        self.cut = False
        self.drop: dict[str, int] = {}
        self.dropped: dict[str, int] = {}
        self._parser = mav.MAVLink(None)
        self._parser.robust_parsing = True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._from_vehicle, selectors.EVENT_READ)
        sel.register(self._to_link, selectors.EVENT_READ)
        while not self._stop.is_set():
            for key, _ in sel.select(timeout=0.05):
                sock: socket.socket = key.fileobj  # type: ignore[assignment]
                try:
                    data, addr = sock.recvfrom(65536)
                except OSError:
                    continue
                if self.cut:
                    continue
                if sock is self._from_vehicle:
                    self._vehicle_addr = addr
                    self._to_link.sendto(data, self.link_addr)
                elif self._vehicle_addr is not None and self._keep(data):
                    self._from_vehicle.sendto(data, self._vehicle_addr)
        sel.close()

    def _keep(self, data: bytes) -> bool:
        try:
            msgs = self._parser.parse_buffer(data) or []
        except mav.MAVError:
            return True
        for m in msgs:
            t = m.get_type()
            if self.drop.get(t, 0) > 0:
                self.drop[t] -= 1
                self.dropped[t] = self.dropped.get(t, 0) + 1
                return False
        return True

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self._from_vehicle.close()
        self._to_link.close()


def free_udp_port() -> int:
    """A UDP port nobody listens on now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Rig:
    clock: SimClock
    vehicle: SimVehicle
    server: VehicleServer
    link: MavLink
    relay: Relay | None


@contextmanager
def rig(
    *,
    vehicle: VehicleParams = TEST_VEHICLE,
    battery_pct: float = 100.0,
    relay: bool = False,
    wind: WindParams | None = None,
    link: LinkParams | None = None,
    seed: int = 1,
    charger: bool = True,
) -> Iterator[Rig]:
    """A vehicle at the anchor with a charger there, served and running, and a link to it
    (over TCP, or over UDP through a :class:`Relay`)."""
    clock = SimClock(SPEEDUP)
    v = SimVehicle(
        *ANCHOR, seed=seed, params=vehicle, region=REGION, start_s=clock.now_s(),
        battery_pct=battery_pct, wind=wind,
    )  # fmt: skip
    if charger:
        v.add_charger(*ANCHOR, radius_m=2.0)
    rl = None
    if relay:
        link_port = free_udp_port()
        rl = Relay(link_port)
        srv = VehicleServer(v, clock, tcp_port=None, udp_out=("127.0.0.1", rl.vehicle_port))
        url = f"udp:127.0.0.1:{link_port}"
    else:
        srv = VehicleServer(v, clock, tcp_port=0)
        url = f"tcp:127.0.0.1:{srv.tcp_port}"
    runner = SimRunner([srv], clock).start()
    lk = None
    try:
        lk = MavLink.connect(url, clock, link)
        yield Rig(clock, v, srv, lk, rl)
    finally:
        if lk is not None:
            lk.close()
        runner.stop()
        if rl is not None:
            rl.close()


def mission(
    r: Rig,
    plan: FlightPlan,
    out: Path,
    params: MissionParams = TEST_MISSION,
    **kw: Any,
) -> DroneMission:
    """A mission over the rig's link, writing its flight under ``out``."""

    def upload(rec: SurveyRecord, fid: str, extra: dict[str, Any]) -> Path:
        return write_survey_flight(out / fid, fid, rec, extra=extra)

    return DroneMission(r.link, plan, upload, params=params, truth=r.vehicle, **kw)


def states(m: DroneMission) -> list[str]:
    """The states the mission went through, in order, repeats folded."""
    out: list[str] = []
    for e in m.events:
        if not out or out[-1] != e.state:
            out.append(e.state)
    return out


def when(m: DroneMission, state: str, f: Callable[[], None]) -> None:
    """Call ``f`` once, when the mission enters ``state``."""
    done = []

    def on(ev: Any) -> None:
        if ev.state == state and not done:
            done.append(1)
            f()

    m.subscribe(on)
