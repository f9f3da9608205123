"""The alignment error: how far image points land from where the true pose puts them."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skyquery.align.types import FramePose
from skyquery.arrays import FloatArray
from skyquery.errors import FlightFormatError, ParamError
from skyquery.flight.groundtruth import read_poses
from skyquery.geo.camera import Camera, Intrinsics, Pose


def grid_px(intr: Intrinsics, n: int = 5) -> FloatArray:
    """An ``n x n`` grid of pixels spread over the image (10 % to 90 % of each side)."""
    if n < 1:
        raise ParamError(f"grid size must be >= 1, got {n}")
    f = np.linspace(0.1, 0.9, n) if n > 1 else np.array([0.5])
    u, v = np.meshgrid(f * intr.width_px, f * intr.height_px)
    return np.column_stack([u.ravel(), v.ravel()])


def apply_h(H: FloatArray, uv_px: FloatArray) -> FloatArray:
    """Apply a 3x3 homography to (N, 2) points."""
    p = np.column_stack([uv_px, np.ones(len(uv_px))]) @ np.asarray(H, dtype=np.float64).T
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(p[:, :2] / p[:, 2:3], dtype=np.float64)


def ground_error_m(
    intr: Intrinsics, H_img_to_world: FloatArray, true_pose: Pose, n: int = 5
) -> FloatArray:
    """Ground-position errors (metres) of an ``n x n`` pixel grid: estimated vs true pose.

    Examples
    --------
    >>> intr = Intrinsics.from_fov(640, 360, 63.0)
    >>> pose = Pose(0.0, 0.0, 60.0, 0.0)
    >>> H = Camera(intr, Pose(1.0, 0.0, 60.0, 0.0)).H_img_to_world()
    >>> [round(float(e), 6) for e in ground_error_m(intr, H, pose, n=2)]
    [1.0, 1.0, 1.0, 1.0]
    """
    uv = grid_px(intr, n)
    est = apply_h(H_img_to_world, uv)
    true = Camera(intr, true_pose).pixel_to_ground(uv)
    return np.asarray(np.hypot(*(est - true).T), dtype=np.float64)


def frame_errors_m(
    intr: Intrinsics, H_img_to_world: FloatArray, true_poses: list[Pose], n: int = 5
) -> FloatArray:
    """Per-frame mean grid error for stacked homographies (N, 3, 3); NaN where H is NaN."""
    out = np.full(len(true_poses), np.nan)
    for k, p in enumerate(true_poses):
        if np.all(np.isfinite(H_img_to_world[k])):
            out[k] = float(np.mean(ground_error_m(intr, H_img_to_world[k], p, n)))
    return out


def read_true_poses(groundtruth_dir: str | Path) -> dict[int, Pose]:
    """The true pose of each frame, from a simulated flight's ``groundtruth/poses.csv``.

    The file is read by :func:`skyquery.flight.groundtruth.read_poses` (columns there;
    metres in the region frame, radians CCW from east).

    Raises
    ------
    ParamError
        When the file is missing, lacks one of its columns, or does not parse.
    """
    try:
        p = read_poses(groundtruth_dir)
    except FlightFormatError as e:
        raise ParamError(str(e)) from None
    return {
        int(k): Pose(
            *(float(c[i]) for c in (p.x_m, p.y_m, p.h_m, p.yaw_rad, p.pitch_rad, p.roll_rad))
        )
        for i, k in enumerate(p.frame_idx)
    }


@dataclass(frozen=True)
class TruthError:
    """Per-frame alignment errors against the true poses, and their summary (metres)."""

    per_frame_m: FloatArray
    median_m: float
    p90_m: float
    n_frames: int

    def __str__(self) -> str:
        return (
            f"error vs true poses: median {self.median_m:.2f} m, p90 {self.p90_m:.2f} m "
            f"({self.n_frames} frames)"
        )


def truth_error(
    intr: Intrinsics, frames: Sequence[FramePose], truth: Mapping[int, Pose]
) -> TruthError:
    """Each frame's mean grid error (:func:`frame_errors_m`) against its true pose.

    Frames without a true pose, or without a homography, get NaN and are left out of
    the median and p90.
    """
    known = [f for f in frames if f.frame_idx in truth]
    err = np.full(len(frames), np.nan)
    if known:
        H = np.stack([f.H_img_to_world for f in known])
        e = frame_errors_m(intr, H, [truth[f.frame_idx] for f in known])
        idx = [k for k, f in enumerate(frames) if f.frame_idx in truth]
        err[idx] = e
    ok = err[np.isfinite(err)]
    if len(ok) == 0:
        return TruthError(err, float("nan"), float("nan"), 0)
    return TruthError(err, float(np.median(ok)), float(np.quantile(ok, 0.9)), len(ok))
