"""Fly N drones at once: N missions over MAVLink, against simulated vehicles or given links.

:func:`fly_fleet` runs one :class:`~skyquery.fleet.mission.DroneMission` per route file,
each in its own thread with its own link. Without connection strings it starts one
simulated vehicle per route (:mod:`skyquery.fleet.vehicle_sim`, all driven by one runner
thread over one shared accelerated :class:`~skyquery.fleet.clock.SimClock`), each standing
on its own pad: pad i is ``pad_spacing_m * i`` east of the route's depot, so that no two
vehicles share a spot and none is ever moved except by flying. Each vehicle's pad has a
charger. A flight directory is written per landing, under ``out/<drone>/`` (the video, when
on, rendered by the simulator from the vehicle's true track, as an SD card would hold it).

With a simulated ``world``, the drone whose pad is the world's pad (the depot) also gets
the simulated downward camera (:class:`SimPadCamera`) and lands on the marker; the others
land on GPS, since the world draws one marker.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from skyquery.errors import ParamError, SkyQueryError
from skyquery.fleet.clock import SimClock
from skyquery.fleet.mavlink import LinkParams, MavLink, check_url
from skyquery.fleet.mission import (
    DroneMission,
    MissionEvent,
    MissionParams,
    MissionResult,
    State,
)
from skyquery.fleet.physics import SimVehicle, VehicleParams, WindParams
from skyquery.fleet.routefile import FlightPlan, read_route_file
from skyquery.fleet.upload import SurveyRecord, VideoParams, write_survey_flight
from skyquery.fleet.vehicle_sim import SimRunner, VehicleServer
from skyquery.sim.outdir import check_out_dir
from skyquery.sim.world import World


@dataclass(frozen=True)
class FleetParams:
    """How a fleet run is simulated and flown.

    Parameters
    ----------
    speedup : float
        Simulated seconds per wall second.
    seed : int
        Seeds vehicle i with ``seed + i``.
    video : bool
        Render the survey video (needs a world).
    video_scale, fps : float
        The survey camera (the paper's camera scaled; 0.5 = 960 x 540) and frame rate.
    pad_spacing_m : float
        Distance between neighbouring pads.
    charger_radius_m : float
        A vehicle landed within this of its pad's centre charges.
    vehicle : VehicleParams
        The simulated vehicles' settings.
    wind : WindParams
        The wind, shared by all vehicles (gusts differ by seed).
    mission : MissionParams
        The missions' thresholds.
    link : LinkParams
        The links' timeouts.
    """

    speedup: float = 20.0
    seed: int = 0
    video: bool = False
    video_scale: float = 0.5
    fps: float = 10.0
    pad_spacing_m: float = 10.0
    charger_radius_m: float = 1.5
    # DISARM_DELAY off: under acceleration a stalled controller would be disarmed between
    # its arm and takeoff commands (touchdown still disarms).
    vehicle: VehicleParams = field(default_factory=lambda: VehicleParams(disarm_delay_s=0.0))
    wind: WindParams = field(default_factory=WindParams)
    mission: MissionParams = field(default_factory=MissionParams)
    link: LinkParams = field(default_factory=LinkParams)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speedup) and 0.0 < self.speedup <= 1000.0):
            raise ParamError(f"expected a speed-up in (0, 1000], got {self.speedup!r}")
        if not (0.05 <= self.video_scale <= 2.0):
            raise ParamError(f"expected a video scale in [0.05, 2], got {self.video_scale!r}")
        if not (1.0 <= self.fps <= 60.0):
            raise ParamError(f"expected a video frame rate in [1, 60], got {self.fps!r}")
        if not (math.isfinite(self.pad_spacing_m) and self.pad_spacing_m >= 3.0):
            raise ParamError(f"expected pads at least 3 m apart, got {self.pad_spacing_m!r}")
        if not (self.charger_radius_m > 0):
            raise ParamError(f"expected a charger radius > 0 m, got {self.charger_radius_m!r}")


class SimPadCamera:
    """The simulated vehicle's downward camera (:class:`~skyquery.fleet.downcam.
    DownwardCamera`), rendered from its true pose: the precision landing's eyes."""

    def __init__(self, vehicle: SimVehicle, world: World) -> None:
        from skyquery.fleet.downcam import LENS_HEIGHT_ON_GROUND_M, DownwardCamera

        self.vehicle = vehicle
        self._cam = DownwardCamera(world)
        self._min_alt_m = LENS_HEIGHT_ON_GROUND_M
        # The first frame draws the basemap's tiles around the pad (seconds of wall time):
        # draw them now, on the ground, not during the landing.
        px, py = world.pad_center_m
        self._cam.frame(px, py, 10.0, 0.0)

    def capture(self, alt_m: float, t_s: float) -> tuple[Any, Any] | None:
        """The frame and camera model now (None below the lowest lens height)."""
        x, y, z = (float(c) for c in self.vehicle.true_position_enu_m())
        h = z + self._min_alt_m  # the lens above the skids (mission.LENS_HEIGHT_M)
        yaw = self.vehicle.attitude.yaw_rad
        img = self._cam.frame(x, y, h, yaw, t_s=t_s)
        return img, self._cam.camera(x, y, h, yaw)


@dataclass
class SimFleet:
    """Simulated vehicles on loopback, one per plan, and their runner."""

    clock: SimClock
    vehicles: list[SimVehicle]
    servers: list[VehicleServer]
    runner: SimRunner
    pads_lonlat: list[tuple[float, float]]

    @property
    def urls(self) -> list[str]:
        """The connection strings of the vehicles (TCP on loopback)."""
        return [f"tcp:127.0.0.1:{s.tcp_port}" for s in self.servers]

    def stop(self) -> None:
        """Stop the runner and close every socket."""
        self.runner.stop()


def pad_lonlat(plan: FlightPlan, index: int, spacing_m: float) -> tuple[float, float]:
    """Pad ``index`` of a fleet: ``spacing_m * index`` east of the plan's depot."""
    x, y = plan.region.to_local([plan.depot_lonlat[0]], [plan.depot_lonlat[1]])
    lon, lat = plan.region.to_lonlat([float(x[0]) + spacing_m * index], [float(y[0])])
    return float(lon[0]), float(lat[0])


def start_sim_fleet(plans: Sequence[FlightPlan], p: FleetParams) -> SimFleet:
    """One simulated vehicle per plan on its own pad, served on TCP, running."""
    clock = SimClock(p.speedup)
    vehicles, servers, pads = [], [], []
    try:
        for i, plan in enumerate(plans):
            pad = pad_lonlat(plan, i, p.pad_spacing_m)
            v = SimVehicle(
                *pad,
                seed=p.seed + i,
                wind=p.wind,
                params=p.vehicle,
                region=plan.region,
                start_s=clock.now_s(),
                sysid=i + 1,
            )
            v.add_charger(*pad, radius_m=p.charger_radius_m)
            vehicles.append(v)
            servers.append(VehicleServer(v, clock, tcp_port=0))
            pads.append(pad)
    except BaseException:
        for s in servers:
            s.close()
        raise
    runner = SimRunner(servers, clock).start()
    return SimFleet(clock, vehicles, servers, runner, pads)


def check_plans(plans: Sequence[FlightPlan]) -> None:
    """Refuse two plans for one drone (their flight folders would collide)."""
    seen: set[str] = set()
    for plan in plans:
        if plan.drone in seen:
            raise ParamError(f"expected one route per drone, got two for {plan.drone!r}")
        seen.add(plan.drone)


def fly_fleet(
    plans: Sequence[FlightPlan],
    out_dir: str | Path,
    p: FleetParams | None = None,
    *,
    connect: Sequence[str] | None = None,
    world: World | None = None,
    on_event: Callable[[MissionEvent], None] | None = None,
    missions_out: list[DroneMission] | None = None,
) -> list[MissionResult]:
    """Fly every plan at once (see the module docstring); one result per plan, in order.

    ``connect`` gives one connection string per plan (real vehicles or external
    simulators, with a real-time clock unless ``p.speedup`` says otherwise); without it
    the vehicles are simulated here. ``missions_out`` receives the missions as they
    start (to abort one from another thread).
    """
    p = p or FleetParams()
    if not plans:
        raise ParamError("expected at least one route, got none")
    check_plans(plans)
    if connect is not None:
        if len(connect) != len(plans):
            raise ParamError(
                f"expected one connection string per route ({len(plans)}), got {len(connect)}"
            )
        for u in connect:
            check_url(u)
    if p.video and world is None:
        raise ParamError("video needs a simulated world (--world), got none")
    out = Path(out_dir)
    check_out_dir(out)
    sim = start_sim_fleet(plans, p) if connect is None else None
    clock = sim.clock if sim is not None else SimClock(p.speedup)
    urls = sim.urls if sim is not None else list(connect or [])
    results: list[MissionResult | None] = [None] * len(plans)
    errors: list[BaseException] = []
    lock = threading.Lock()

    def fly(i: int) -> None:
        plan = plans[i]
        link = None
        try:
            link = MavLink.connect(urls[i], clock, p.link, target_system=0)
            vehicle = sim.vehicles[i] if sim is not None else None
            pad = sim.pads_lonlat[i] if sim is not None else plan.depot_lonlat
            camera = None
            if vehicle is not None and world is not None and i == 0:
                camera = SimPadCamera(vehicle, world)
            video = VideoParams(_scaled(p.video_scale), p.fps, p.seed + i) if p.video else None

            def upload(rec: SurveyRecord, fid: str, extra: dict[str, Any]) -> Path:
                dest = out / plan.drone / fid
                return write_survey_flight(dest, fid, rec, world=world, video=video, extra=extra)

            m = DroneMission(
                link,
                plan,
                upload,
                params=p.mission,
                pad_lonlat=pad,
                pad_camera=camera,
                truth=vehicle,
                flight_id=f"{plan.drone}-{int(clock.now_s())}",
            )
            if on_event is not None:
                m.subscribe(lambda ev: _locked(lock, on_event, ev))
            if missions_out is not None:
                with lock:
                    missions_out.append(m)
            results[i] = m.run()
        except BaseException as e:
            with lock:
                errors.append(e)
        finally:
            if link is not None:
                link.close()

    threads = [threading.Thread(target=fly, args=(i,), daemon=True) for i in range(len(plans))]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        if sim is not None:
            sim.stop()
    if errors:
        raise errors[0]
    return [r for r in results if r is not None]


def _locked(lock: threading.Lock, f: Callable[[MissionEvent], None], ev: MissionEvent) -> None:
    with lock:
        f(ev)


def _scaled(scale: float) -> Any:
    from skyquery.sim.render import paper_camera

    return paper_camera(scale)


class MissionFailedError(SkyQueryError, RuntimeError):
    """A mission ended in the ``failed`` state (the message is its reason)."""


def fly_one(
    url: str,
    plan: FlightPlan,
    out_dir: str | Path,
    *,
    pad: tuple[float, float] | None = None,
    speedup: float = 1.0,
    mission: MissionParams | None = None,
    link: LinkParams | None = None,
    on_event: Callable[[MissionEvent], None] | None = None,
) -> MissionResult:
    """Fly ``plan`` on the vehicle at ``url`` and write its flight directory at ``out_dir``.

    ``speedup`` must be the vehicle's (1 for a real vehicle or SITL in real time). Raises
    :class:`~skyquery.fleet.mavlink.LinkError` when the vehicle does not answer and
    :class:`MissionFailedError` when the mission fails (geofence, upload, link, ...).
    """
    check_url(url)
    out = Path(out_dir)
    check_out_dir(out)
    clock = SimClock(speedup)
    lk = MavLink.connect(url, clock, link)
    try:

        def upload(rec: SurveyRecord, fid: str, extra: dict[str, Any]) -> Path:
            return write_survey_flight(out, fid, rec, extra=extra)

        m = DroneMission(
            lk,
            plan,
            upload,
            params=mission,
            pad_lonlat=pad,
            flight_id=f"{plan.drone}-{int(clock.now_s())}",
        )
        if on_event is not None:
            m.subscribe(on_event)
        res = m.run()
    finally:
        lk.close()
    if res.state is State.FAILED:
        raise MissionFailedError(f"mission of {plan.drone} failed: {res.reason}")
    return res


def read_routes_dir(routes: str | Path) -> list[FlightPlan]:
    """Every ``*.json`` route file of a folder, in name order (at least one)."""
    d = Path(routes)
    if not d.is_dir():
        raise ParamError(f"expected a folder of route files for --routes, got {d}")
    files = sorted(d.glob("*.json"))
    if not files:
        raise ParamError(f"expected route files (*.json) in {d}, found none")
    return [read_route_file(f) for f in files]
