"""The upload: a landed drone's survey as a flight directory (:mod:`skyquery.flight.io`).

What the mission recorded becomes, in the flight directory's conventions:

* ``telemetry.csv``: the survey's GLOBAL_POSITION_INT as the link received it (noisy GPS,
  stamped with the vehicle's own clock), with ATTITUDE's heading and BATTERY_STATUS
  (extras ``speed_mps``, ``battery_pct``, ``pitch_deg``, ``roll_deg``);
* ``video.mp4`` (when video is on and a simulated world is given): rendered by the
  simulator's renderer along the **true** flown track, the vehicle's truth log,
  interpolated to the frame rate; as a real drone's camera would film what is truly below
  it while its GPS says something slightly different;
* ``groundtruth/poses.csv`` (simulated vehicles): the true camera pose of every frame;
* ``flight.json``: id, drone, region, camera, start time, and the mission's summary.

It is written under a hidden ``.partial`` name and renamed when complete
(:func:`skyquery.flight.io.staged_dir`), so a crash never leaves a half-written flight.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skyquery.fleet.physics import TruthLog
from skyquery.flight.groundtruth import TruePoses, write_poses
from skyquery.flight.io import (
    FILES_KEY,
    FLIGHT_JSON,
    GROUNDTRUTH_DIR,
    TELEMETRY_CSV,
    staged_dir,
    write_flight_json,
)
from skyquery.flight.model import Flight, Telemetry
from skyquery.flight.telemetry.csv import write_csv
from skyquery.geo.camera import Intrinsics, Pose
from skyquery.geo.crs import Region
from skyquery.sim.world import World

#: The survey camera when none is given: the paper's camera at half scale, 960 x 540.
DEFAULT_VIDEO_SCALE = 0.5


@dataclass
class SurveyRecord:
    """What one mission recorded over its survey (the columns grow while it flies)."""

    drone: str
    region: Region
    t_s: list[float] = field(default_factory=list)
    lon: list[float] = field(default_factory=list)
    lat: list[float] = field(default_factory=list)
    alt_m: list[float] = field(default_factory=list)
    yaw_deg: list[float] = field(default_factory=list)
    speed_mps: list[float] = field(default_factory=list)
    battery_pct: list[float] = field(default_factory=list)
    pitch_deg: list[float] = field(default_factory=list)
    roll_deg: list[float] = field(default_factory=list)
    truth: TruthLog | None = None
    #: When recording started (the flight's start when nothing was recorded).
    start_t_s: float = math.nan

    def __len__(self) -> int:
        return len(self.t_s)

    def add(self, **row: float) -> None:
        """Append one telemetry row (every column by name)."""
        if self.t_s and row["t_s"] <= self.t_s[-1]:
            return  # a duplicate or reordered datagram
        for k, v in row.items():
            getattr(self, k).append(float(v))

    def telemetry(self) -> Telemetry:
        """The recorded rows as :class:`~skyquery.flight.model.Telemetry`."""
        return Telemetry.from_columns(
            t=self.t_s,
            lon=self.lon,
            lat=self.lat,
            alt_m=self.alt_m,
            yaw_deg=self.yaw_deg,
            extra={
                "speed_mps": self.speed_mps,
                "battery_pct": self.battery_pct,
                "pitch_deg": self.pitch_deg,
                "roll_deg": self.roll_deg,
            },
            source="mavlink",
        )


@dataclass(frozen=True)
class VideoParams:
    """How the simulator films the survey: camera, frame rate, renderer seed."""

    intrinsics: Intrinsics = field(default_factory=lambda: _paper_camera(DEFAULT_VIDEO_SCALE))
    fps: float = 10.0
    seed: int = 0
    crf: int = 28


def _paper_camera(scale: float) -> Intrinsics:
    from skyquery.sim.render import paper_camera

    return paper_camera(scale)


def write_survey_flight(
    out_dir: str | Path,
    flight_id: str,
    record: SurveyRecord,
    *,
    world: World | None = None,
    video: VideoParams | None = None,
    extra: Mapping[str, Any] | None = None,
    on_frame: Callable[[int, int], None] | None = None,
) -> Path:
    """Write the flight directory of one survey; returns its path.

    ``world`` and ``video`` together render ``video.mp4`` from ``record.truth``; without
    them the directory holds telemetry (and ground truth) only, like the simulator's fast
    mode.
    """
    out = Path(out_dir)
    tel = record.telemetry()
    intr = (video or VideoParams()).intrinsics
    fps = video.fps if video is not None else 0.0
    with staged_dir(out) as tmp:
        write_csv(tel, tmp / TELEMETRY_CSV)
        start_t = float(tel.t[0]) if len(tel) else record.start_t_s
        if record.truth is not None and len(record.truth) >= 2:
            start_t = float(record.truth.t_s[0])
            rate = video.fps if video is not None else 10.0
            poses = _frame_poses(record.truth, rate)
            gt = tmp / GROUNDTRUTH_DIR
            gt.mkdir()
            write_poses(gt, poses)
            if video is not None and world is not None:
                _render(world, video, poses, tmp / "video.mp4", on_frame)
        files = sorted(p.relative_to(tmp).as_posix() for p in tmp.rglob("*") if p.is_file())
        flight = Flight(
            id=flight_id,
            drone=record.drone,
            region=record.region,
            camera=intr,
            start_t=start_t,
            fps=fps,
            extra={
                **(extra or {}),
                "render": video is not None and world is not None,
                FILES_KEY: files,
            },
        )
        write_flight_json(flight, tmp / FLIGHT_JSON)
    return out


def _frame_poses(truth: TruthLog, fps: float) -> TruePoses:
    """The truth log interpolated to frame times ``t0, t0 + 1/fps, ...``."""
    t0, t1 = float(truth.t_s[0]), float(truth.t_s[-1])
    n = math.floor((t1 - t0) * fps + 1e-9) + 1
    t = t0 + np.arange(n, dtype=np.float64) / fps
    yaw = np.unwrap(truth.yaw_rad)

    def at(col: np.ndarray) -> np.ndarray:
        return np.asarray(np.interp(t, truth.t_s, col), dtype=np.float64)

    yaw_t = np.mod(at(yaw) + np.pi, 2 * np.pi) - np.pi
    zeros = np.zeros(n)  # the gimbal holds the camera at nadir whatever the body's tilt
    return TruePoses(
        np.arange(n), t, at(truth.x_m), at(truth.y_m), at(truth.z_m), yaw_t, zeros, zeros
    )


def _render(
    world: World,
    video: VideoParams,
    poses: TruePoses,
    path: Path,
    on_frame: Callable[[int, int], None] | None,
) -> None:
    from skyquery.sim.agents import Agents, AgentsParams
    from skyquery.sim.render import Renderer, RenderParams, VideoWriter

    intr = video.intrinsics
    renderer = Renderer(world, intr, RenderParams(seed=video.seed))
    t0 = float(poses.t[0])
    agents = Agents(world.plan, AgentsParams(seed=video.seed), t0, float(poses.t[-1] - t0) + 1.0)
    writer = VideoWriter(path, intr.width_px, intr.height_px, video.fps, crf=video.crf)
    n = len(poses)
    try:
        for k in range(n):
            h = max(float(poses.h_m[k]), 0.5)
            pose = Pose(float(poses.x_m[k]), float(poses.y_m[k]), h, float(poses.yaw_rad[k]))
            t = float(poses.t[k])
            writer.write(renderer.render(pose, agents.states(t), t - t0, k))
            if on_frame is not None:
                on_frame(k + 1, n)
    finally:
        writer.close()
