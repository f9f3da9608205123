"""One drone's life as a state machine, over a MAVLink link.

::

    idle -> preflight -> takeoff -> survey -> return -> precision_landing -> charging
         -> upload -> idle                          (any state -> failed, with the reason)

``preflight``
    The link is up, the GPS has a 3D fix, the battery holds at least ``min_start_pct``,
    and every waypoint is inside the geofence (a violation fails here, **before** anything
    is uploaded). The route becomes a mission (home, NAV_TAKEOFF, DO_CHANGE_SPEED, one
    NAV_WAYPOINT per cell at the survey altitude, with its dwell as hold time) and is
    uploaded; a stalled upload is retried (:meth:`MavLink.upload_mission`), then reported.
``takeoff``
    GUIDED, arm (retried while the GPS is still settling), NAV_TAKEOFF to the survey
    altitude.
``survey``
    MISSION_START (AUTO); the telemetry is recorded and, on a simulated vehicle, its true
    track (for the video). It ends when the last waypoint is reached, or early on a
    failsafe: **low battery** (what is left, less what the flight home costs at the
    measured drain, is below ``reserve_pct``), an **operator abort** (:meth:`abort`), or
    the vehicle changing mode by itself (its own battery or GCS failsafe).
``return``
    GUIDED to the pad at the survey altitude, then down to ``approach_alt_m``. When the
    vehicle is already returning by itself (RTL after a failsafe) it is left to land.
``precision_landing``
    With a pad camera, the landing controller (:mod:`skyquery.fleet.landing`) centres the
    vehicle on the pad's marker by GUIDED velocities; without one, LAND mode on GPS.
``charging``
    On the pad until the battery reaches ``charge_to_pct``; a battery that does not rise
    within ``charge_check_s`` means the vehicle is off the charger, which is reported.
``upload``
    The flight directory (:mod:`skyquery.fleet.upload`).

**Link loss.** When nothing is heard for ``link_lost_s``, the mission records the loss;
the vehicle's own GCS failsafe (FS_GCS_ENABLE, on ArduCopter and in the simulator) flies it
home. If the link comes back, the mission follows the vehicle's RTL to the ground; if it
does not within ``link_regain_s``, the mission fails with that reason.

Every transition is a :class:`MissionEvent` (JSON-able: :meth:`MissionEvent.to_dict`),
logged, kept in :attr:`DroneMission.events`, and passed to every subscriber
(:meth:`DroneMission.subscribe`), which is what a server streams.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, fields
from enum import StrEnum
from pathlib import Path
from typing import Any, Protocol

from skyquery.errors import ParamError, SkyQueryError
from skyquery.fleet.clock import SimClock
from skyquery.fleet.geofence import GeofenceError
from skyquery.fleet.mavlink import (
    CommandRejectedError,
    LinkError,
    MavLink,
    MissionUploadError,
)
from skyquery.fleet.physics import (
    CMD_DO_CHANGE_SPEED,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    NavItem,
)
from skyquery.fleet.routefile import FlightPlan
from skyquery.fleet.upload import SurveyRecord

log = logging.getLogger(__name__)
#: How the precision landing is flown (see :class:`MissionParams`).
PRECISION_METHODS = ("controller", "landing_target")
#: Height of a downward camera's lens above the vehicle's skids (the simulator's, too).
LENS_HEIGHT_M = 0.15


class State(StrEnum):
    """The mission's states, in flying order (``failed`` ends a mission early)."""

    IDLE = "idle"
    PREFLIGHT = "preflight"
    TAKEOFF = "takeoff"
    SURVEY = "survey"
    RETURN = "return"
    PRECISION_LANDING = "precision_landing"
    CHARGING = "charging"
    UPLOAD = "upload"
    FAILED = "failed"


class MissionAbortedError(SkyQueryError, RuntimeError):
    """The operator aborted the mission before it took off."""


@dataclass(frozen=True)
class MissionEvent:
    """One transition: when, which drone, from and to which state, why, and where.

    ``t_s`` is simulated Unix seconds; position and battery are the last telemetry
    (NaN before any). ``detail`` holds what the state adds (the flight directory, the
    upload's attempts, the landing error when the simulator knows it).
    """

    t_s: float
    drone: str
    state: str
    previous: str
    reason: str
    lon: float
    lat: float
    alt_m: float
    battery_pct: float
    detail: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict (NaN becomes None)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


@dataclass(frozen=True)
class MissionParams:
    """The mission's thresholds and timeouts (simulated seconds).

    Parameters
    ----------
    min_start_pct : float
        Preflight refuses to start below this charge.
    reserve_pct : float
        The survey returns early when the charge, less the estimated cost of the flight
        home, falls to this.
    link_lost_s : float
        Silence on the link after which it counts as lost.
    link_regain_s : float
        How long a lost link may stay lost before the mission fails.
    approach_alt_m : float
        Height over the pad at which the precision landing starts.
    charge_to_pct : float
        Charging ends here.
    charge_check_s, charge_timeout_s : float
        The battery must rise within ``charge_check_s``; charging gives up after
        ``charge_timeout_s``.
    arm_timeout_s, takeoff_timeout_s, land_timeout_s : float
        Limits of those phases; the survey's limit is computed from the route.
    control_period_s : float
        The precision-landing loop's period.
    precision_method : {"controller", "landing_target"}
        ``controller``: our landing controller flies GUIDED velocities (the camera-to-
        command latency is in the loop, so it wants real time or a small speed-up);
        ``landing_target``: the autopilot's LAND mode, fed LANDING_TARGET fixes
        (ArduPilot's PLND_TYPE = 1), which closes the loop on board.
    """

    min_start_pct: float = 50.0
    reserve_pct: float = 20.0
    link_lost_s: float = 5.0
    link_regain_s: float = 300.0
    approach_alt_m: float = 10.0
    charge_to_pct: float = 95.0
    charge_check_s: float = 120.0
    charge_timeout_s: float = 4 * 3600.0
    arm_timeout_s: float = 60.0
    takeoff_timeout_s: float = 120.0
    land_timeout_s: float = 240.0
    control_period_s: float = 0.1
    precision_method: str = "landing_target"

    def __post_init__(self) -> None:
        if self.precision_method not in PRECISION_METHODS:
            raise ParamError(
                f"expected precision_method in {PRECISION_METHODS}, got {self.precision_method!r}"
            )
        for f in fields(self):
            if f.name == "precision_method":
                continue
            v = float(getattr(self, f.name))
            if not (math.isfinite(v) and v > 0):
                raise ParamError(f"mission {f.name} must be a finite number > 0, got {v!r}")
        if not (self.reserve_pct < self.min_start_pct <= 100 and self.charge_to_pct <= 100):
            raise ParamError(
                "mission percentages must satisfy reserve < min_start <= 100 and "
                f"charge_to <= 100, got {self.reserve_pct}, {self.min_start_pct}, "
                f"{self.charge_to_pct}"
            )


class PadCamera(Protocol):
    """A downward camera for the precision landing (a companion computer's, or the
    simulator's): one frame and the camera model it was taken with, or None."""

    def capture(self, alt_m: float, t_s: float) -> tuple[Any, Any] | None: ...


class TruthRecorder(Protocol):
    """The simulator's truth log of a vehicle (:class:`~skyquery.fleet.physics.SimVehicle`)."""

    def start_truth_log(self, hz: float) -> None: ...

    def stop_truth_log(self) -> Any: ...


@dataclass(frozen=True)
class MissionResult:
    """How a mission ended."""

    drone: str
    state: State
    reason: str
    flight_dir: Path | None
    events: tuple[MissionEvent, ...]


#: Writes the flight directory: ``(record, flight_id) -> path``.
Uploader = Callable[[SurveyRecord, str, dict[str, Any]], Path]


class DroneMission:
    """One drone's mission over ``link`` (see the module docstring).

    Parameters
    ----------
    link : MavLink
        A connected link.
    plan : FlightPlan
        The route file.
    uploader : callable
        Writes the flight directory (:func:`skyquery.fleet.upload.write_survey_flight`
        bound to an output folder).
    params : MissionParams
        Thresholds and timeouts.
    pad_lonlat : tuple of float or None
        The landing pad (None: the route's depot).
    pad_camera : PadCamera or None
        A downward camera for the precision landing (None: land on GPS).
    truth : TruthRecorder or None
        A simulated vehicle whose true track films the survey video.
    flight_id : str
        The flight's id.
    """

    def __init__(
        self,
        link: MavLink,
        plan: FlightPlan,
        uploader: Uploader,
        *,
        params: MissionParams | None = None,
        pad_lonlat: tuple[float, float] | None = None,
        pad_camera: PadCamera | None = None,
        truth: TruthRecorder | None = None,
        flight_id: str = "flight",
    ) -> None:
        self.link = link
        self.plan = plan
        self.params = params or MissionParams()
        self.pad_lonlat = pad_lonlat or plan.depot_lonlat
        self.pad_camera = pad_camera
        self.truth = truth
        self.flight_id = flight_id
        self._uploader = uploader
        self.state = State.IDLE
        self.events: list[MissionEvent] = []
        self._subscribers: list[Callable[[MissionEvent], None]] = []
        self._abort = threading.Event()
        self._abort_reason = ""
        self._record = SurveyRecord(plan.drone, plan.region)
        self._recording = False
        self._start_pct = math.nan
        self._start_t_s = math.nan
        self.summary: dict[str, Any] = {}
        self._battery_check_s = -math.inf
        link.listeners.append(self._on_message)

    @property
    def clock(self) -> SimClock:
        """The link's clock."""
        return self.link.clock

    # ------------------------------------------------------------------ events

    def subscribe(self, callback: Callable[[MissionEvent], None]) -> None:
        """Call ``callback(event)`` on every transition (from the mission's thread)."""
        self._subscribers.append(callback)

    def abort(self, reason: str = "operator abort") -> None:
        """Ask the mission to stop: before takeoff it fails; in the air it returns home."""
        self._abort_reason = reason
        self._abort.set()

    def status(self) -> dict[str, Any]:
        """The last event as a JSON-able dict (the state ``idle`` before any)."""
        if not self.events:
            return {"drone": self.plan.drone, "state": self.state.value}
        return self.events[-1].to_dict()

    def _to(self, state: State, reason: str, **detail: Any) -> None:
        s = self.link.status
        ev = MissionEvent(
            self.clock.now_s(),
            self.plan.drone,
            state.value,
            self.state.value,
            reason,
            s.lon,
            s.lat,
            s.alt_m,
            s.battery_pct,
            dict(detail),
        )
        self.state = state
        self.events.append(ev)
        log.info("%s: %s -> %s (%s)", ev.drone, ev.previous, ev.state, reason)
        for f in self._subscribers:
            f(ev)

    # ------------------------------------------------------------------ the run

    def run(self) -> MissionResult:
        """Fly the mission to its end; returns how it ended (it never raises for a
        failure of the flight: that is the ``failed`` state with its reason)."""
        flight_dir: Path | None = None
        try:
            items = self._preflight()
            self._upload_mission(items)
            self._takeoff()
            why = self._survey()
            self._return(why)
            self._land()
            self._charge()
            flight_dir = self._upload()
            self._to(State.IDLE, "mission complete", flight_dir=str(flight_dir))
        except (
            GeofenceError,
            MissionUploadError,
            MissionAbortedError,
            LinkError,
            CommandRejectedError,
        ) as e:
            self._fail(str(e))
        return MissionResult(
            self.plan.drone,
            self.state,
            self.events[-1].reason if self.events else "",
            flight_dir,
            tuple(self.events),
        )

    def _fail(self, reason: str) -> None:
        """Fail; a vehicle still in the air is sent home first (best effort)."""
        s = self.link.status
        if s.armed and not s.on_ground and not self.link.silent_for(self.params.link_lost_s):
            try:
                self.link.rtl()
            except (LinkError, CommandRejectedError) as e:
                reason += f"; RTL also failed: {e}"
        self._to(State.FAILED, reason)

    def _pump(self) -> None:
        self.link.pump(0.02)

    def _check_abort_on_ground(self) -> None:
        if self._abort.is_set():
            raise MissionAbortedError(f"mission aborted before takeoff: {self._abort_reason}")

    # ------------------------------------------------------------------ preflight

    def _preflight(self) -> list[NavItem]:
        self._to(State.PREFLIGHT, "mission started")
        plan, p, link = self.plan, self.params, self.link
        pts = [(w.lon, w.lat) for w in plan.waypoints]
        plan.geofence.check(pts, plan.alt_m)
        link.wait(lambda: not math.isnan(link.status.battery_pct), 10.0, "BATTERY_STATUS")
        if link.status.battery_pct < p.min_start_pct:
            raise CommandRejectedError(
                f"preflight: battery at {link.status.battery_pct:.0f}%, expected at least "
                f"{p.min_start_pct:.0f}% to start"
            )
        link.wait(lambda: link.status.gps_fix_type >= 3, p.arm_timeout_s, "a 3D GPS fix")
        self._check_abort_on_ground()
        return mission_items(plan)

    def _upload_mission(self, items: list[NavItem]) -> None:
        attempts = self.link.upload_mission(items)
        self.summary["upload_attempts"] = attempts
        self._to(
            State.PREFLIGHT,
            f"mission of {len(items) - 1} items uploaded",
            attempts=attempts,
            items=len(items) - 1,
        )

    # ------------------------------------------------------------------ flying

    def _takeoff(self) -> None:
        link, p = self.link, self.params
        self._check_abort_on_ground()
        self._to(State.TAKEOFF, f"taking off to {self.plan.alt_m:g} m")
        link.set_mode("GUIDED")
        deadline = self.clock.deadline(p.arm_timeout_s)
        while True:
            try:
                link.arm()
                break
            except CommandRejectedError:
                if deadline.expired():
                    raise
                self._sleep(2.0)
        self._start_pct = link.status.battery_pct
        self._start_t_s = self.clock.now_s()
        link.takeoff(self.plan.alt_m)
        link.wait(
            lambda: link.status.alt_m >= 0.95 * self.plan.alt_m,
            p.takeoff_timeout_s,
            f"the climb to {self.plan.alt_m:g} m",
        )

    def _survey(self) -> str:
        link, p = self.link, self.params
        last_seq = len(self.plan.waypoints) + 2  # items: home, takeoff, speed, waypoints
        self._to(State.SURVEY, f"flying {len(self.plan.waypoints)} waypoints")
        link.status.reached.clear()
        link.mission_start()
        self._start_recording()
        limit_s = 3 * self._route_time_s() + 120.0
        deadline = self.clock.deadline(limit_s)
        while True:
            self._pump()
            s = link.status
            if last_seq in s.reached:
                return "route complete"
            if self._abort.is_set():
                return self._abort_reason
            if link.silent_for(p.link_lost_s):
                return self._link_lost()
            if s.mode in ("RTL", "LAND"):
                self._vehicle_returning = True
                return f"the vehicle switched to {s.mode} by itself"
            if self._battery_low():
                return f"low battery ({s.battery_pct:.0f}%)"
            if deadline.expired():
                return f"the survey took longer than {limit_s:.0f} s"

    _vehicle_returning = False

    def _link_lost(self) -> str:
        """Wait for a lost link to return; the vehicle flies home by its own failsafe."""
        p, link = self.params, self.link
        lost_at = self.clock.now_s() - link.link_age_s
        self._to(
            self.state,
            f"link lost for {link.link_age_s:.1f} s; the vehicle's failsafe takes over",
            link_lost=True,
        )
        deadline = self.clock.deadline(p.link_regain_s)
        # Back when a HEARTBEAT newer than the loss arrives (it carries the mode the
        # vehicle chose meanwhile).
        while link.status.heartbeat_t_s <= lost_at + p.link_lost_s:
            if deadline.expired():
                raise LinkError(
                    f"link lost at {lost_at:.1f} s and not back within {p.link_regain_s:g} s; "
                    "the vehicle was left to its own failsafe"
                )
            self._pump()
        self._vehicle_returning = True
        return f"link lost for {self.clock.now_s() - lost_at:.1f} s"

    def _battery_low(self) -> bool:
        """Whether the charge left, less the flight home, is down to the reserve (checked
        once a simulated second: BATTERY_STATUS comes at 1 Hz)."""
        now = self.clock.now_s()
        if now < self._battery_check_s:
            return False
        self._battery_check_s = now + 1.0
        s, p = self.link.status, self.params
        if math.isnan(s.battery_pct) or math.isnan(s.lon):
            return False
        used = self._start_pct - s.battery_pct
        dt = self.clock.now_s() - self._start_t_s
        # Drain per second as measured so far, and at least the hover drain of a
        # typical quadcopter (100 W of 77 Wh) so that an early estimate is not zero.
        rate = max(used / dt if dt > 30 else 0.0, 100.0 / 77.0 / 36.0)
        home_m = self._dist_to_pad_m()
        need = rate * (home_m / self.plan.speed_mps + self.plan.alt_m / 1.0 + 30.0)
        return s.battery_pct - need <= p.reserve_pct

    def _dist_to_pad_m(self) -> float:
        s = self.link.status
        x, y = self.plan.region.to_local([s.lon, self.pad_lonlat[0]], [s.lat, self.pad_lonlat[1]])
        return float(math.hypot(x[1] - x[0], y[1] - y[0]))

    def _route_time_s(self) -> float:
        xy = self.plan.waypoints_m()
        px, py = self.plan.region.to_local([self.pad_lonlat[0]], [self.pad_lonlat[1]])
        pts = [(float(px[0]), float(py[0])), *((float(a), float(b)) for a, b in xy)]
        d = sum(math.dist(pts[k], pts[k + 1]) for k in range(len(pts) - 1))
        return d / self.plan.speed_mps + sum(w.dwell_s for w in self.plan.waypoints)

    def _return(self, why: str) -> None:
        link, p = self.link, self.params
        self._to(State.RETURN, why, vehicle_mode=link.status.mode)
        self._stop_recording()
        if self._vehicle_returning:
            return  # the vehicle's own RTL brings it down; _land waits for it
        link.set_mode("GUIDED")
        lon, lat = self.pad_lonlat
        link.goto(lon, lat, self.plan.alt_m)
        limit = 2 * self._dist_to_pad_m() / self.plan.speed_mps + 60.0
        self._wait_flying(
            lambda: self._dist_to_pad_m() < 1.5 and _speed(link) < 0.5,
            limit,
            "the flight back to the pad",
        )
        link.goto(lon, lat, p.approach_alt_m)
        self._wait_flying(
            lambda: abs(link.status.alt_m - p.approach_alt_m) < 0.5 and _speed(link) < 0.3,
            p.takeoff_timeout_s,
            f"the descent to {p.approach_alt_m:g} m over the pad",
        )

    def _wait_flying(self, done: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Pump until ``done()``; a lost link or the vehicle's own RTL ends the wait."""
        deadline = self.clock.deadline(timeout_s)
        while not done():
            self._pump()
            if self.link.silent_for(self.params.link_lost_s):
                self._link_lost()
                return
            if self.link.status.mode in ("RTL", "LAND"):
                self._vehicle_returning = True
                return
            if deadline.expired():
                raise LinkError(f"timed out after {timeout_s:.0f} s waiting for {what}")

    def _land(self) -> None:
        link, p = self.link, self.params
        if self._vehicle_returning and link.status.mode not in ("RTL", "LAND"):
            # Back from a lost link and the vehicle did not return by itself: land it here.
            self._to(State.PRECISION_LANDING, f"the vehicle is in {link.status.mode}: landing")
            link.set_mode("LAND")
        elif self._vehicle_returning:
            self._to(State.PRECISION_LANDING, f"the vehicle lands by its own {link.status.mode}")
        elif self.pad_camera is None:
            self._to(State.PRECISION_LANDING, "no pad camera: landing on GPS")
            link.set_mode("LAND")
        else:
            self._to(State.PRECISION_LANDING, "landing on the pad's marker")
            self._precision_land()
        link.wait(
            lambda: link.status.on_ground and not link.status.armed,
            p.land_timeout_s,
            "touchdown and disarm",
        )

    def _precision_land(self) -> None:
        """The landing controller's loop: frame, marker fix, GUIDED velocity."""
        # Imported here: OpenCV is the landing module's alone, and GPS landing needs none.
        from skyquery.fleet.aruco import detect_marker
        from skyquery.fleet.landing import LandingController

        link, p = self.link, self.params
        ctl = LandingController()
        deadline = self.clock.deadline(p.land_timeout_s)
        states: dict[str, int] = {}
        next_s = self.clock.now_s()
        camera = self.pad_camera
        if camera is None:
            raise ParamError("precision landing needs a pad camera")
        on_board = p.precision_method == "landing_target"
        if on_board:
            link.set_mode("LAND")
        while not (link.status.on_ground or deadline.expired()):
            self._pump()
            now = self.clock.now_s()
            if now < next_s:
                continue
            next_s = now + p.control_period_s
            s = link.status
            alt = max(s.alt_m, 0.0)
            shot = camera.capture(alt, now) if alt > 0.05 else None
            # The lens sits LENS_HEIGHT_M above the skids; the marker is that much farther.
            fix = None if shot is None else detect_marker(shot[0], shot[1], alt + LENS_HEIGHT_M)
            if on_board:
                states["seen" if fix is not None else "unseen"] = (
                    states.get("seen" if fix is not None else "unseen", 0) + 1
                )
                if fix is not None:
                    link.landing_target(fix.angle_x_rad, fix.angle_y_rad, fix.distance_m)
                continue
            cmd = ctl.update(
                fix,
                alt,
                now,
                vel_enu_mps=(s.ve_mps, s.vn_mps),
                gps_offset_m=self._gps_offset_to_pad_m(),
            )
            states[cmd.state] = states.get(cmd.state, 0) + 1
            if cmd.state == "landed":
                break
            link.set_velocity_enu(cmd.vx_mps, cmd.vy_mps, cmd.vz_mps)
        self.summary["landing_states"] = states
        if not link.status.on_ground:
            link.set_mode("LAND")  # the controller timed out: the autopilot finishes

    def _gps_offset_to_pad_m(self) -> tuple[float, float]:
        s = self.link.status
        x, y = self.plan.region.to_local([s.lon, self.pad_lonlat[0]], [s.lat, self.pad_lonlat[1]])
        return float(x[1] - x[0]), float(y[1] - y[0])

    # ------------------------------------------------------------------ on the ground

    def _charge(self) -> None:
        link, p = self.link, self.params
        start = link.status.battery_pct
        self._to(State.CHARGING, f"charging from {start:.0f}% to {p.charge_to_pct:.0f}%")
        check = self.clock.deadline(p.charge_check_s)
        give_up = self.clock.deadline(p.charge_timeout_s)
        while link.status.battery_pct < p.charge_to_pct:
            self._pump()
            if check.expired() and link.status.battery_pct < start + 1.0:
                self.summary["charged"] = False
                self._to(
                    State.CHARGING,
                    f"not charging after {p.charge_check_s:g} s: the vehicle is off the charger",
                    charged=False,
                )
                return
            if give_up.expired():
                break
        self.summary["charged"] = True
        self.summary["charged_to_pct"] = link.status.battery_pct

    def _upload(self) -> Path:
        self._to(State.UPLOAD, f"writing {len(self._record)} telemetry rows")
        info = {
            "mission": {
                "route": self.plan.source,
                "waypoints": len(self.plan.waypoints),
                "pad": list(self.pad_lonlat),
                "reasons": [e.reason for e in self.events],
                **self.summary,
            }
        }
        return self._uploader(self._record, self.flight_id, info)

    # ------------------------------------------------------------------ recording

    def _start_recording(self) -> None:
        self._recording = True
        self._record.start_t_s = self.clock.now_s()
        if self.truth is not None:
            self.truth.start_truth_log(10.0)

    def _stop_recording(self) -> None:
        if not self._recording:
            return
        self._recording = False
        if self.truth is not None:
            self._record.truth = self.truth.stop_truth_log()

    def _on_message(self, m: Any) -> None:
        if not self._recording or m.get_type() != "GLOBAL_POSITION_INT":
            return
        s = self.link.status
        self._record.add(
            t_s=s.t_s,
            lon=s.lon,
            lat=s.lat,
            alt_m=s.alt_m,
            yaw_deg=s.yaw_deg,
            speed_mps=math.hypot(s.vn_mps, s.ve_mps),
            battery_pct=s.battery_pct,
            pitch_deg=math.degrees(s.pitch_rad) if math.isfinite(s.pitch_rad) else math.nan,
            roll_deg=math.degrees(s.roll_rad) if math.isfinite(s.roll_rad) else math.nan,
        )

    def _sleep(self, sim_s: float) -> None:
        deadline = self.clock.deadline(sim_s)
        while not deadline.expired():
            self._pump()


def mission_items(plan: FlightPlan) -> list[NavItem]:
    """The route as ArduCopter mission items: home, takeoff, speed, the waypoints."""
    home = NavItem(CMD_NAV_WAYPOINT, plan.depot_lonlat[0], plan.depot_lonlat[1], 0.0)
    items = [
        home,
        NavItem(CMD_NAV_TAKEOFF, 0.0, 0.0, plan.alt_m),
        NavItem(CMD_DO_CHANGE_SPEED, param1=1.0, param2=plan.speed_mps),
    ]
    items += [
        NavItem(CMD_NAV_WAYPOINT, w.lon, w.lat, plan.alt_m, w.dwell_s) for w in plan.waypoints
    ]
    return items


def _speed(link: MavLink) -> float:
    s = link.status
    return math.hypot(s.vn_mps, s.ve_mps)
