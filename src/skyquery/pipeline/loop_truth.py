"""The simulator's truth for a flight the fleet flew: what the camera saw, frame by frame.

A landed flight directory holds ``groundtruth/poses.csv`` (the vehicle's true camera
track). :func:`add_flight_truth` adds ``footprints.csv`` and ``objects.csv`` from those
poses and the city's agents, as :func:`skyquery.sim.scenario.run_flight` writes them for a
scripted flight, so that the ``'groundtruth'`` detection source (video off) and the
scores against the truth can read them.

The agents are one :class:`~skyquery.sim.agents.Agents` per simulated UTC day (its seed
the loop's agents seed plus the day's number, so that no two days repeat each other: with
one seed every day would be the same day, which a time-of-day model would learn by
heart), so every flight of a day, by any drone, sees the same cars.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skyquery.flight.groundtruth import (
    TrueFootprints,
    TrueObjects,
    TruePoses,
    groundtruth_dir,
    read_poses,
    write_footprints,
    write_objects,
    write_poses,
)
from skyquery.flight.io import read_flight_dir
from skyquery.geo.camera import Camera, Pose
from skyquery.sim.agents import Agents, AgentsParams
from skyquery.sim.objects import CLASSES
from skyquery.sim.render import object_boxes_px
from skyquery.sim.world import World

DAY_S = 86400.0
#: The columns of :class:`~skyquery.flight.groundtruth.TruePoses` after ``frame_idx``.
POSE_FIELDS = ("t", "x_m", "y_m", "h_m", "yaw_rad", "pitch_rad", "roll_rad")


@dataclass
class CityTruth:
    """The city's agents, one window per simulated UTC day (built when first needed; the
    day's seed is ``seed`` plus the day's number since the epoch)."""

    world: World
    seed: int = 0
    _days: dict[int, Agents] = field(default_factory=dict)

    def agents(self, t_s: float) -> Agents:
        """The agents of the UTC day holding ``t_s`` (the window runs 2 h past midnight,
        so a flight that crosses it stays in one window)."""
        day = math.floor(t_s / DAY_S)
        if day not in self._days:
            self._days[day] = Agents(self.world.plan, AgentsParams(seed=self.seed + day),
                                     day * DAY_S, DAY_S + 7200.0)  # fmt: skip
        return self._days[day]


def add_flight_truth(flight_dir: Path, city: CityTruth, sample_hz: float = 2.0) -> int:
    """Write the true footprints and objects of ``flight_dir``'s frames (every
    ``1/sample_hz`` s of its true poses); returns the number of object rows.

    A flight without video has no frames of its own: its sampled poses become its frames
    (``poses.csv`` rewritten with them, numbered from 0).

    Rewriting gives the same files (the agents are a function of the seed and the day),
    so a loop that stops between the landing and this call can call it again.
    """
    fd = read_flight_dir(flight_dir, require_media=False)
    gt = groundtruth_dir(flight_dir)
    poses = read_poses(gt)
    if len(poses) == 0:
        return 0
    rate_hz = (
        (len(poses) - 1) / max(float(poses.t[-1] - poses.t[0]), 1e-9) if len(poses) > 1 else 1.0
    )
    step = max(1, round(rate_hz / sample_hz))
    keep = np.arange(0, len(poses), step)
    tmp = gt / ".truth-tmp"
    tmp.mkdir(exist_ok=True)
    if fd.video_path is None and fd.frames_dir is None and step > 1:
        # No video: the frames are the sampled poses, numbered 0, 1, ... The tracker steps
        # frame by frame (a gap in frame_idx is frames without a detection), so the 10 Hz
        # truth log's numbers, kept every 5th, would end every track after max_age.
        poses = TruePoses(np.arange(len(keep)), *(getattr(poses, c)[keep] for c in POSE_FIELDS))
        write_poses(tmp, poses)
        keep = np.arange(len(keep))
    agents = city.agents(float(poses.t[0]))
    intr = fd.flight.camera
    W, H = float(intr.width_px), float(intr.height_px)
    border = np.array([[0.0, 0.0], [W, 0.0], [W, H], [0.0, H]])
    corners = np.empty((len(keep), 4, 2))
    rows: list[np.ndarray] = []
    for n, k in enumerate(keep):
        h = max(float(poses.h_m[k]), 0.5)
        cam = Camera(intr, Pose(float(poses.x_m[k]), float(poses.y_m[k]), h,
                                float(poses.yaw_rad[k])))  # fmt: skip
        fp = cam.pixel_to_ground(border)
        corners[n] = fp
        objs = agents.states(float(poses.t[k]))
        m = ((objs.x_m > fp[:, 0].min() - 5) & (objs.x_m < fp[:, 0].max() + 5)
             & (objs.y_m > fp[:, 1].min() - 5) & (objs.y_m < fp[:, 1].max() + 5))  # fmt: skip
        objs = objs.select(m)
        boxes = object_boxes_px(cam, objs)
        seen = (boxes[:, 2] > 0) & (boxes[:, 0] < W) & (boxes[:, 3] > 0) & (boxes[:, 1] < H)
        if not seen.any():
            continue
        o, b = objs.select(seen), boxes[seen]
        b = np.column_stack([np.clip(b[:, 0], 0, W), np.clip(b[:, 1], 0, H),
                             np.clip(b[:, 2], 0, W), np.clip(b[:, 3], 0, H)])  # fmt: skip
        rows.append(np.column_stack([np.full(len(o), k), o.object_id, o.cls, o.x_m, o.y_m,
                                     o.heading_rad, o.length_m, o.width_m, b]))  # fmt: skip
    obj = np.vstack(rows) if rows else np.zeros((0, 12))
    objects = TrueObjects(
        frame_idx=obj[:, 0].astype(np.int64),
        object_id=obj[:, 1].astype(np.int64),
        cls=np.asarray(CLASSES, dtype=object)[obj[:, 2].astype(np.int64)],
        x_m=obj[:, 3],
        y_m=obj[:, 4],
        heading_rad=obj[:, 5],
        length_m=obj[:, 6],
        width_m=obj[:, 7],
        box_px=obj[:, 8:12],
    )
    # Written beside, then renamed: a reader never sees half a file.
    write_footprints(tmp, TrueFootprints(keep.astype(np.int64), corners))
    write_objects(tmp, objects)
    for f in tmp.iterdir():
        os.replace(f, gt / f.name)
    tmp.rmdir()
    return len(obj)
