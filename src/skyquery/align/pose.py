"""Geometry of the fast method: the paper's equations (1)-(2) and the frame-pose fit.

Camera angles and world rays
----------------------------
For a nadir camera with heading ``alpha`` (CCW from east), the pixel with normalised
image coordinates ``(xn, yn) = (tan theta_x, tan theta_y)`` sees the ground along the
world direction ``(ex, ey, -1)`` with ``ex = sin(a) xn - cos(a) yn`` and
``ey = -cos(a) xn - sin(a) yn`` (the camera frame of :mod:`skyquery.geo.camera`). The
paper's equations (1)-(2), written with that rotation, are then linear in the group's
position ``s = (s.x, s.y, s.h)``::

    s.x + ex * s.h = d.x + ex * d.h
    s.y + ey * s.h = d.y + ey * d.h

Each observation adds two rows; the normal equations ``A^T A s = A^T b`` are accumulated
per group (3 x 3 and 3 numbers each), so a group's least-squares position is available at
any time and its observations need not be kept.

Frame pose
----------
Against ground points, a nadir frame is a 2-D similarity: ``world_xy = c + D R(alpha - pi/2)
(xn, -yn)``, with ``c`` the camera's ground position and ``D`` its height above the points.
It is fitted robustly with OpenCV's RANSAC 4-DOF estimator.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt

from skyquery.arrays import FloatArray, IndexArray
from skyquery.geo.camera import Pose


def ray_components(
    xn: FloatArray, yn: FloatArray, yaw_rad: FloatArray | float
) -> tuple[FloatArray, FloatArray]:
    """World ground-offset per metre of height, ``(ex, ey)``, of normalised pixels."""
    s, c = np.sin(yaw_rad), np.cos(yaw_rad)
    return s * xn - c * yn, -c * xn - s * yn


def accumulate(
    ATA: FloatArray,
    ATb: FloatArray,
    group: IndexArray,
    xn: FloatArray,
    yn: FloatArray,
    d_x: FloatArray | float,
    d_y: FloatArray | float,
    d_h: FloatArray | float,
    d_yaw: FloatArray | float,
    unique: bool = False,
    weight: float = 1.0,
) -> None:
    """Add observations to the per-group normal equations (in place, vectorised).

    ``ATA`` is (G, 3, 3) and ``ATb`` (G, 3); ``group`` gives each observation's row.
    ``unique=True`` promises that no row repeats (one frame's observations), which allows
    a plain indexed add instead of the slower unbuffered ``np.add.at``. The camera
    position and heading may be scalars (one frame) or one value per observation.
    ``weight`` scales every observation (an anchored pose counts more than a GPS one).
    """
    ex, ey = ray_components(xn, yn, d_yaw)
    bx = d_x + ex * d_h
    by = d_y + ey * d_h
    n = len(group)
    upd = np.zeros((n, 3, 3))
    upd[:, 0, 0] = 1.0
    upd[:, 1, 1] = 1.0
    upd[:, 0, 2] = upd[:, 2, 0] = ex
    upd[:, 1, 2] = upd[:, 2, 1] = ey
    upd[:, 2, 2] = ex * ex + ey * ey
    rhs = np.column_stack([bx, by, ex * bx + ey * by])
    if weight != 1.0:
        upd *= weight
        rhs *= weight
    if unique:
        ATA[group] += upd
        ATb[group] += rhs
        return
    np.add.at(ATA, group, upd)
    np.add.at(ATb, group, rhs)


def solve_groups(ATA: FloatArray, ATb: FloatArray, height_prior_weight: float) -> FloatArray:
    """Least-squares ``(s.x, s.y, s.h)`` of each group (G, 3).

    A prior ``s.h = 0`` of weight ``height_prior_weight`` keeps groups seen without
    parallax (a hovering drone) solvable; with parallax it hardly matters.
    """
    A = ATA.copy()
    A[:, 2, 2] += height_prior_weight + 1e-9
    A[:, 0, 0] += 1e-9
    A[:, 1, 1] += 1e-9
    return np.asarray(np.linalg.solve(A, ATb[..., None])[..., 0], dtype=np.float64)


def fit_nadir_pose(
    xn: FloatArray,
    yn: FloatArray,
    world_xy: FloatArray,
    thresh_m: float,
    min_inliers: int,
) -> tuple[Pose, npt.NDArray[np.bool_], float] | None:
    """RANSAC fit of a nadir pose to (normalised pixel, ground point) pairs.

    Returns ``(pose, inlier mask, rms residual in metres)``, or None when fewer than
    ``min_inliers`` pairs agree (or the fit is degenerate).
    """
    n = len(xn)
    if n < max(min_inliers, 3):
        return None
    src = np.ascontiguousarray(np.column_stack([xn, -yn]), dtype=np.float64)
    dst = np.ascontiguousarray(world_xy, dtype=np.float64)
    # Normalise the source so the RANSAC threshold (in destination units) stays metres.
    M, inl = cv2.estimateAffinePartial2D(
        src.reshape(-1, 1, 2),
        dst.reshape(-1, 1, 2),
        method=cv2.RANSAC,
        ransacReprojThreshold=float(thresh_m),
        maxIters=500,
        confidence=0.995,
        refineIters=10,
    )
    if M is None or inl is None:
        return None
    mask = inl.ravel().astype(bool)
    if int(mask.sum()) < min_inliers:
        return None
    D = math.hypot(float(M[0, 0]), float(M[1, 0]))
    if not (math.isfinite(D) and D > 1.0):
        return None
    beta = math.atan2(float(M[1, 0]), float(M[0, 0]))
    yaw = math.atan2(math.sin(beta + math.pi / 2), math.cos(beta + math.pi / 2))
    pred = src @ M[:, :2].T + M[:, 2]
    rms = float(np.sqrt(np.mean(np.sum((pred[mask] - dst[mask]) ** 2, axis=1))))
    return Pose(float(M[0, 2]), float(M[1, 2]), D, yaw), mask, rms


def ground_points(
    xn: FloatArray, yn: FloatArray, pose: Pose, ground_h_m: float | FloatArray = 0.0
) -> FloatArray:
    """Where normalised pixels of a nadir pose meet the plane at ``ground_h_m`` (N, 2): one
    height for all, or one per pixel (N,)."""
    ex, ey = ray_components(xn, yn, pose.yaw_rad)
    D = pose.h_m - ground_h_m
    return np.column_stack([pose.x_m + D * ex, pose.y_m + D * ey])
