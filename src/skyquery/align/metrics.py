"""The alignment error: how far image points land from where the true pose puts them."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from skyquery.errors import ParamError
from skyquery.geo.camera import Camera, Intrinsics, Pose

FloatArray = npt.NDArray[np.float64]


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
