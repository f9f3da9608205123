"""The loop's simulated fleet: vehicles that live for the whole loop, each behind a radio.

:func:`skyquery.fleet.fleet_run.fly_fleet` starts fresh vehicles for each call. The loop
needs the same vehicles round after round: each takes off from where it landed, with the
charge it has, on one accelerated :class:`~skyquery.fleet.clock.SimClock` that keeps
running between rounds (while the flights are processed the drones sit on their pads,
charging). So this module keeps one :class:`~skyquery.fleet.vehicle_sim.SimRunner` and
flies each round's plans with :class:`~skyquery.fleet.mission.DroneMission`, as
``fly_fleet`` does, with the vehicles' truth logs for the video and ground truth.

Each vehicle is reached through a :class:`Radio`, a TCP relay on loopback that can be cut
(nothing passes either way), so that a test or an operator can take a drone's link away
mid-route; the vehicle's own GCS failsafe then flies it home.
"""

from __future__ import annotations

import contextlib
import math
import selectors
import socket
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from skyquery.errors import ParamError, SkyQueryError
from skyquery.fleet.clock import SimClock
from skyquery.fleet.fleet_run import FleetParams, SimPadCamera
from skyquery.fleet.mavlink import MavLink
from skyquery.fleet.mission import DroneMission, MissionEvent, MissionResult, State
from skyquery.fleet.physics import SimVehicle
from skyquery.fleet.routefile import FlightPlan
from skyquery.fleet.upload import SurveyRecord, VideoParams, write_survey_flight
from skyquery.fleet.vehicle_sim import SimRunner, VehicleServer
from skyquery.geo.crs import Region
from skyquery.sim.world import World

#: Wall seconds a relayed write may wait for its reader before the connection is dropped.
SEND_TIMEOUT_S = 5.0
#: The streams ``telemetry_hz`` slows: the ones faster than 1 Hz by default.
FAST_STREAMS: tuple[str, ...] = ("GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD")


class Radio:
    """A TCP relay between a ground station and one vehicle's MAVLink port.

    ``cut = True`` drops every byte both ways (a radio out of range); the connections stay
    open, so the link comes back when ``cut`` is cleared.
    """

    def __init__(self, vehicle_port: int) -> None:
        self._vehicle_addr = ("127.0.0.1", vehicle_port)
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listen.bind(("127.0.0.1", 0))
        self._listen.listen(4)
        self._listen.setblocking(False)
        self.cut = False
        self._pairs: dict[socket.socket, socket.socket] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="skyquery-radio", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The connection string a ground station uses."""
        return f"tcp:127.0.0.1:{self._listen.getsockname()[1]}"

    def _loop(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._listen, selectors.EVENT_READ)
        try:
            while not self._stop.is_set():
                for key, _ in sel.select(timeout=0.05):
                    sock: socket.socket = key.fileobj  # type: ignore[assignment]
                    if sock is self._listen:
                        self._accept(sel)
                        continue
                    try:
                        data = sock.recv(65536)
                    except OSError:
                        data = b""
                    other = self._pairs.get(sock)
                    if not data or other is None:
                        self._close_pair(sel, sock)
                        continue
                    if not self.cut:
                        try:
                            other.sendall(data)
                        except OSError:  # a closed or stalled peer (TimeoutError included)
                            self._close_pair(sel, sock)
        finally:
            for s in list(self._pairs):
                self._close_pair(sel, s)
            sel.close()

    def _accept(self, sel: selectors.BaseSelector) -> None:
        try:
            gcs, _ = self._listen.accept()
        except (BlockingIOError, InterruptedError):
            return
        veh = socket.create_connection(self._vehicle_addr, timeout=5.0)
        for s in (gcs, veh):
            # Blocking with a timeout: a read only follows the selector's "readable", a
            # write delivers every byte (a dropped chunk would garble the MAVLink stream),
            # and a peer that takes nothing for SEND_TIMEOUT_S is dropped, not waited for.
            s.settimeout(SEND_TIMEOUT_S)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sel.register(s, selectors.EVENT_READ)
        self._pairs[gcs], self._pairs[veh] = veh, gcs

    def _close_pair(self, sel: selectors.BaseSelector, sock: socket.socket) -> None:
        other = self._pairs.pop(sock, None)
        for s in (sock, other):
            if s is None:
                continue
            self._pairs.pop(s, None)
            with contextlib.suppress(KeyError, ValueError):
                sel.unregister(s)
            s.close()

    def close(self) -> None:
        """Stop relaying and close every socket."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._listen.close()


@dataclass
class LoopFleet:
    """The loop's vehicles, one per pad, their radios and runner, on one clock."""

    clock: SimClock
    names: list[str]
    vehicles: list[SimVehicle]
    servers: list[VehicleServer]
    radios: list[Radio]
    runner: SimRunner
    pads_lonlat: list[tuple[float, float]]

    def stop(self) -> None:
        """Stop the vehicles and the radios."""
        self.runner.stop()
        for r in self.radios:
            r.close()


def start_loop_fleet(
    names: Sequence[str],
    region: Region,
    pads_lonlat: Sequence[tuple[float, float]],
    p: FleetParams,
    start_s: float,
    telemetry_hz: float | None = None,
) -> LoopFleet:
    """One simulated vehicle per name, standing charged on its pad (with a charger) at
    simulated time ``start_s``, served on TCP behind a :class:`Radio`, running.

    ``telemetry_hz`` sets the vehicles' position, attitude and speed streams
    (:data:`FAST_STREAMS`) at boot, as an autopilot's ``SRn_*`` parameters do, instead of
    their defaults (10, 10 and 4 Hz). Each message costs the same CPU per simulated second
    whatever the speed-up, so at a high speed-up on a loaded machine the ground stations
    fall behind the stream and their commands' acks arrive too late; fewer messages keep
    them up. The loop's poses come from the vehicles' truth logs, not from telemetry.
    """
    if telemetry_hz is not None and not (math.isfinite(telemetry_hz) and telemetry_hz > 0):
        raise ParamError(f"expected a telemetry rate > 0 Hz, got {telemetry_hz!r}")
    rates = None if telemetry_hz is None else dict.fromkeys(FAST_STREAMS, float(telemetry_hz))
    clock = SimClock(p.speedup, start_s=start_s)
    vehicles, servers, radios = [], [], []
    try:
        for i, pad in enumerate(pads_lonlat):
            v = SimVehicle(*pad, seed=p.seed + i, wind=p.wind, params=p.vehicle, region=region,
                           start_s=clock.now_s(), sysid=i + 1)  # fmt: skip
            v.add_charger(*pad, radius_m=p.charger_radius_m)
            vehicles.append(v)
            servers.append(VehicleServer(v, clock, tcp_port=0, rates_hz=rates))
            radios.append(Radio(int(servers[-1].tcp_port or 0)))
    except BaseException:
        for s in servers:
            s.close()
        for r in radios:
            r.close()
        raise
    runner = SimRunner(servers, clock).start()
    return LoopFleet(clock, list(names), vehicles, servers, radios, runner, list(pads_lonlat))


def fly_round(
    fleet: LoopFleet,
    plans: Sequence[FlightPlan],
    out: Path,
    p: FleetParams,
    *,
    world: World | None,
    precision_landing: bool,
    on_event: Callable[[MissionEvent], None] | None = None,
    on_start: Callable[[str, DroneMission], None] | None = None,
) -> list[MissionResult]:
    """Fly each plan on the vehicle of its drone, all at once; one result per plan.

    A drone that cannot be reached (no heartbeat) gets a ``failed`` result with the link's
    message, and the others fly on.

    A flight directory is written per landing under ``out/<drone>/<flight id>``. With
    ``precision_landing`` the drone on the world's pad (the first) lands on its marker
    with the simulated downward camera; the others land on GPS.
    """
    index = {n: i for i, n in enumerate(fleet.names)}
    results: list[MissionResult | None] = [None] * len(plans)
    errors: list[BaseException] = []
    lock = threading.Lock()

    def fly(k: int) -> None:
        plan = plans[k]
        i = index[plan.drone]
        vehicle = fleet.vehicles[i]
        link = None
        try:
            link = MavLink.connect(fleet.radios[i].url, fleet.clock, p.link, target_system=0)
            camera = None
            if precision_landing and world is not None and i == 0:
                camera = SimPadCamera(vehicle, world)
            video = None
            if p.video and world is not None:
                from skyquery.sim.render import paper_camera

                video = VideoParams(paper_camera(p.video_scale), p.fps, p.seed)

            def upload(rec: SurveyRecord, fid: str, extra: dict[str, Any]) -> Path:
                dest = out / plan.drone / fid
                return write_survey_flight(dest, fid, rec, world=world, video=video, extra=extra)

            m = DroneMission(link, plan, upload, params=p.mission, pad_lonlat=fleet.pads_lonlat[i],
                             pad_camera=camera, truth=vehicle,
                             flight_id=f"{plan.drone}-{int(fleet.clock.now_s())}")  # fmt: skip
            if on_event is not None:
                m.subscribe(lambda ev: _locked(lock, on_event, ev))
            if on_start is not None:
                on_start(plan.drone, m)
            results[k] = m.run()
        except SkyQueryError as e:  # no link at all (a mission's own failures are results)
            results[k] = MissionResult(plan.drone, State.FAILED, str(e), None, ())
        except BaseException as e:
            with lock:
                errors.append(e)
        finally:
            if link is not None:
                link.close()

    threads = [threading.Thread(target=fly, args=(k,), daemon=True) for k in range(len(plans))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    return [r for r in results if r is not None]


def _locked(lock: threading.Lock, f: Callable[[MissionEvent], None], ev: MissionEvent) -> None:
    with lock:
        f(ev)
