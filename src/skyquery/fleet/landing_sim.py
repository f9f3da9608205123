"""Closed-loop landings in the simulator: vehicle, rendered camera, detector, controller.

:func:`fly_landing` flies one seeded landing on the pad of a simulated world, in one of
three ways (:data:`METHODS`):

``precision``
    Our loop: each control tick renders the downward frame from the vehicle's **true**
    pose (:class:`~skyquery.fleet.downcam.DownwardCamera`), finds the marker in it
    (:func:`~skyquery.fleet.aruco.detect_marker`), and sends the
    :class:`~skyquery.fleet.landing.LandingController`'s velocity to the vehicle in GUIDED.
``gps``
    The baseline: the autopilot's own LAND mode at the pad's GPS position, no camera.
``autopilot``
    The autopilot's precision landing: LAND mode, fed a LANDING_TARGET
    (:meth:`~skyquery.fleet.physics.SimVehicle.landing_target`) from every detection.

Every landing starts the same way for a seed: the vehicle takes off ``approach_m`` from
the pad, flies to the pad's GPS position at ``start_alt_m`` (so its true position is off by
its GPS error) and settles there. The landing error is the distance from the vehicle's true
touchdown point to the pad's true centre (:attr:`skyquery.sim.world.World.pad_center_m`):
the simulator's ground truth, which no part of the loop reads.

The vehicle's velocity over ground reaches the controller with white noise
(``vel_noise_mps``), as an autopilot's velocity estimate would. The controller is given the
vehicle's height (0 on its legs); the camera looks from
:data:`~skyquery.fleet.downcam.LENS_HEIGHT_ON_GROUND_M` higher, and the detector is given
that height.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from typing import Protocol

from skyquery.arrays import Image
from skyquery.errors import ParamError
from skyquery.fleet.aruco import PAD_MARKER, MarkerSpec, detect_marker
from skyquery.fleet.downcam import LENS_HEIGHT_ON_GROUND_M, DownwardCamera
from skyquery.fleet.landing import LandingController, LandingParams
from skyquery.fleet.physics import SimVehicle, WindParams

#: How a landing is flown (see the module docstring).
METHODS = ("precision", "gps", "autopilot")


class FrameSource(Protocol):
    """What the loop needs of a camera: a frame from a true pose (``DownwardCamera``)."""

    def frame(
        self, x_m: float, y_m: float, alt_m: float, yaw_rad: float, t_s: float = 0.0
    ) -> Image: ...


def _default_wind() -> WindParams:
    return WindParams(mean_east_mps=3.0, mean_north_mps=-1.5, gust_std_mps=0.8, gust_tau_s=3.0)


@dataclass(frozen=True)
class LandingRunParams:
    """The set-up of one simulated landing.

    Parameters
    ----------
    start_alt_m : float
        Height over the pad's GPS position where the landing starts.
    gps_error_m : float
        The vehicle's horizontal RMS GPS bias.
    wind : WindParams
        Mean wind and gusts (seeded per landing by the vehicle).
    control_hz : float
        Camera frames and controller updates per second.
    vel_noise_mps : float
        White noise on the velocity the controller is given, per axis.
    approach_m : float
        How far from the pad the vehicle takes off.
    timeout_s : float
        Simulated seconds the landing may take.
    """

    start_alt_m: float = 10.0
    gps_error_m: float = 2.0
    wind: WindParams = field(default_factory=_default_wind)
    control_hz: float = 15.0
    vel_noise_mps: float = 0.05
    approach_m: float = 6.0
    timeout_s: float = 120.0

    def __post_init__(self) -> None:
        checks = {
            "start_alt_m": (2.0, 100.0),
            "gps_error_m": (0.0, 50.0),
            "control_hz": (1.0, 100.0),
            "vel_noise_mps": (0.0, 2.0),
            "approach_m": (0.0, 500.0),
            "timeout_s": (10.0, 3600.0),
        }
        for name, (lo, hi) in checks.items():
            v = getattr(self, name)
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ParamError(f"landing run {name} must be in [{lo}, {hi}], got {v!r}")


@dataclass(frozen=True)
class LandingResult:
    """How one simulated landing went.

    Attributes
    ----------
    method : str
        One of :data:`METHODS`.
    seed : int
        The vehicle's seed (GPS bias and gusts).
    error_m : float
        Horizontal distance from the true touchdown point to the pad's centre; NaN when the
        vehicle did not land within the timeout.
    touchdown_m : (float, float)
        Where it ended, east and north of the pad's centre.
    landed : bool
        Whether the vehicle touched down and disarmed.
    duration_s : float
        Simulated seconds from the start of the landing to touchdown (or the timeout).
    gps_offset_m : float
        The horizontal distance from the start point to the pad (the GPS error then).
    gps_error_end_m : float
        The vehicle's horizontal GPS error at the end (where it thinks it is minus where
        it is): where a GPS landing ends, give or take the gusts.
    frames : int
        Frames rendered; ``fixes``: frames in which the marker was found.
    fixes : int
        See ``frames``.
    states : tuple of (float, str)
        The controller's state changes as ``(seconds since the start, state)``.
    """

    method: str
    seed: int
    error_m: float
    touchdown_m: tuple[float, float]
    landed: bool
    duration_s: float
    gps_offset_m: float
    gps_error_end_m: float
    frames: int
    fixes: int
    states: tuple[tuple[float, str], ...]

    @property
    def state_names(self) -> tuple[str, ...]:
        """The states in the order they were entered."""
        return tuple(s for _, s in self.states)


def start_vehicle(
    camera: DownwardCamera, seed: int, run: LandingRunParams
) -> tuple[SimVehicle, tuple[float, float]]:
    """A vehicle hovering at ``start_alt_m`` over the pad's GPS position, and the pad.

    Returns the vehicle and the pad's true centre (local metres of the world's region).
    """
    world = camera.world
    pad_x, pad_y = world.pad_center_m
    rng = random.Random(f"landing-start-{seed}")
    a = rng.uniform(0.0, 2.0 * math.pi)
    hx, hy = pad_x + run.approach_m * math.cos(a), pad_y + run.approach_m * math.sin(a)
    lon, lat = world.region.to_lonlat([hx], [hy])
    v = SimVehicle(
        float(lon[0]),
        float(lat[0]),
        seed=seed,
        gps_error_m=run.gps_error_m,
        wind=run.wind,
        region=world.region,
    )
    v.step(v.params.gps_fix_after_s + 0.5)
    v.set_mode("GUIDED")
    v.arm()
    v.takeoff(run.start_alt_m)
    v.step(0.1)
    v.goto_enu(pad_x, pad_y, run.start_alt_m)
    # Fly there, then hover 3 s more: the gusts keep it moving by a few decimetres.
    for _ in range(int(120.0 / 0.1)):
        v.step(0.1)
        est = v.estimated_position_enu_m()
        if math.hypot(est[0] - pad_x, est[1] - pad_y) < 1.0 and abs(est[2] - run.start_alt_m) < 0.5:
            break
    else:  # pragma: no cover - the approach takes a few seconds
        raise RuntimeError(f"seed {seed}: the vehicle did not reach the pad's GPS position")
    v.step(3.0)
    return v, (pad_x, pad_y)


def fly_landing(
    camera: DownwardCamera,
    seed: int,
    method: str = "precision",
    *,
    run: LandingRunParams | None = None,
    landing: LandingParams | None = None,
    marker: MarkerSpec = PAD_MARKER,
    frames: FrameSource | None = None,
) -> LandingResult:
    """Fly one seeded landing (see the module docstring).

    Parameters
    ----------
    camera : DownwardCamera
        The world and the downward camera.
    seed : int
        Seeds the vehicle (GPS bias, gusts), its start and the velocity noise.
    method : str
        One of :data:`METHODS`.
    run : LandingRunParams
        The set-up; the issue's (10 m, 2 m GPS error, gusts) by default.
    landing : LandingParams
        The controller's parameters (``precision``).
    marker : MarkerSpec
        The pad's marker.
    frames : FrameSource, optional
        Where frames come from instead of ``camera`` (to occlude the marker in a test).

    Raises
    ------
    ParamError
        ``method`` is not one of :data:`METHODS`.
    """
    if method not in METHODS:
        raise ParamError(f"expected a landing method among {list(METHODS)}, got {method!r}")
    run = run or LandingRunParams()
    src: FrameSource = frames if frames is not None else camera
    v, (pad_x, pad_y) = start_vehicle(camera, seed, run)
    p0 = v.true_position_enu_m()
    gps_offset = math.hypot(p0[0] - pad_x, p0[1] - pad_y)
    rng = random.Random(f"landing-velocity-{seed}")
    ctl = LandingController(landing)
    dt = 1.0 / run.control_hz
    t0 = v.t_s
    states: list[tuple[float, str]] = []
    n_frames = n_fixes = 0
    if method != "precision":
        v.set_mode("LAND")
    while not v.on_ground and v.t_s - t0 < run.timeout_s:
        pos = v.true_position_enu_m()
        yaw = v.attitude.yaw_rad
        lens_m = float(pos[2]) + LENS_HEIGHT_ON_GROUND_M
        fix = None
        if method != "gps":
            img = src.frame(float(pos[0]), float(pos[1]), lens_m, yaw, t_s=v.t_s - t0)
            fix = detect_marker(img, camera.camera(0.0, 0.0, lens_m, yaw), lens_m, marker)
            n_frames += 1
            n_fixes += fix is not None
        if method == "precision":
            vel = v.true_velocity_enu_mps()
            noisy = (
                float(vel[0]) + rng.gauss(0.0, run.vel_noise_mps),
                float(vel[1]) + rng.gauss(0.0, run.vel_noise_mps),
            )
            est = v.estimated_position_enu_m()
            cmd = ctl.update(
                fix,
                float(pos[2]),
                v.t_s,
                vel_enu_mps=noisy,
                gps_offset_m=(pad_x - float(est[0]), pad_y - float(est[1])),
            )
            if not states or states[-1][1] != cmd.state:
                states.append((v.t_s - t0, cmd.state))
            if cmd.state != "landed":
                v.set_velocity_target(cmd.vx_mps, cmd.vy_mps, cmd.vz_mps)
        elif method == "autopilot" and fix is not None:
            v.landing_target(fix.east_m, fix.north_m)
        v.step(dt)
    end = v.true_position_enu_m()
    end_est = v.estimated_position_enu_m()
    landed = v.on_ground and not v.armed
    return LandingResult(
        method=method,
        seed=seed,
        error_m=math.hypot(end[0] - pad_x, end[1] - pad_y) if landed else math.nan,
        touchdown_m=(float(end[0] - pad_x), float(end[1] - pad_y)),
        landed=landed,
        duration_s=v.t_s - t0,
        gps_offset_m=gps_offset,
        gps_error_end_m=math.hypot(end_est[0] - end[0], end_est[1] - end[1]),
        frames=n_frames,
        fixes=n_fixes,
        states=tuple(states),
    )
