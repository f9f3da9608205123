"""A small simulated flight held in memory: frames, noisy fixes and true poses."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from skyquery.align import TelemetryFix, fixes_for_frames
from skyquery.geo.camera import Intrinsics, Pose
from skyquery.sim import (
    DroneParams,
    Renderer,
    RenderParams,
    Route,
    World,
    WorldParams,
    paper_camera,
)
from skyquery.sim.drone import Trajectory, simulate_telemetry


@dataclass
class SimFlight:
    """Frames of an out-and-back flight with its telemetry fixes and ground truth."""

    intr: Intrinsics
    t: np.ndarray
    images: list[np.ndarray]
    fixes: list[TelemetryFix]
    truth: list[Pose]


def make_flight(
    noise: bool,
    seconds: float = 36.0,
    fps: float = 5.0,
    seed: int = 7,
    cam_scale: float = 0.25,
    t0_s: float = 0.0,
) -> SimFlight:
    """East 120 m along y = 0, then back west: the return leg sees the same ground.

    ``seed`` draws the telemetry noise, ``cam_scale`` sizes the frames (of 1920 x 1080)
    and ``t0_s`` is the start time.
    """
    world = World(WorldParams(seed=1))
    route = Route(np.array([[-60.0, 0.0], [60.0, 0.0], [-60.0, 0.0]]))
    drone = (
        DroneParams()
        if noise
        else DroneParams(
            gps_bias_m=0.0,
            gps_noise_m=0.0,
            compass_bias_deg=0.0,
            compass_noise_deg=0.0,
            baro_bias_m=0.0,
            baro_noise_m=0.0,
        )
    )
    traj = Trajectory(route, drone)
    tel, _ = simulate_telemetry(traj, world.region, seconds + 1.0, t0_s, seed=seed)
    intr = paper_camera(cam_scale)
    t = np.arange(int(seconds * fps)) / fps
    s = traj.sample(t)
    truth = [
        Pose(float(s.x_m[k]), float(s.y_m[k]), float(s.h_m[k]), float(s.yaw_rad[k]))
        for k in range(len(t))
    ]
    r = Renderer(world, intr, RenderParams(seed=3))
    images = [r.render(p, t_s=float(t[k]), frame_idx=k).copy() for k, p in enumerate(truth)]
    fixes = fixes_for_frames(tel, world.region, t0_s + t)
    return SimFlight(intr, t0_s + t, images, fixes, truth)


@pytest.fixture(scope="session")
def noisy_flight() -> SimFlight:
    """The flight with the simulator's default GPS/compass/baro noise (seed 7)."""
    return make_flight(noise=True)


@pytest.fixture(scope="session")
def clean_flight() -> SimFlight:
    """The flight with perfect telemetry."""
    return make_flight(noise=False)


@pytest.fixture(scope="session")
def flight_factory():  # type: ignore[no-untyped-def]
    """``make_flight`` itself, for tests that need flights with other seeds or sizes."""
    return make_flight
