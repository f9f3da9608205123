"""Geometry of alignment: the error metric, equations (1)-(2), the RANSAC pose fit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skyquery.align.metrics import ground_error_m
from skyquery.align.pose import accumulate, fit_nadir_pose, ground_points, solve_groups
from skyquery.geo.camera import Camera, Intrinsics, Pose

INTR = Intrinsics.from_fov(640, 360, 63.0)


def test_error_metric_is_the_ground_shift_of_a_translated_pose() -> None:
    """A pose moved 3 m east and 4 m north puts every grid point 5 m off."""
    true = Pose(10.0, -5.0, 60.0, 0.3)
    H = Camera(INTR, Pose(13.0, -1.0, 60.0, 0.3)).H_img_to_world()
    assert np.allclose(ground_error_m(INTR, H, true, n=4), 5.0, atol=1e-9)


def test_error_metric_of_a_yaw_error_grows_with_distance_from_centre() -> None:
    """A yaw error d rotates the ground about the nadir point: error = 2 r sin(d/2)."""
    true = Pose(0.0, 0.0, 60.0, 0.0)
    d = math.radians(2.0)
    H = Camera(INTR, Pose(0.0, 0.0, 60.0, d)).H_img_to_world()
    err = ground_error_m(INTR, H, true, n=3)
    r = np.hypot(*Camera(INTR, true).pixel_to_ground([[320.0, 36.0]])[0])  # top-middle point
    assert err[4] == pytest.approx(0.0, abs=1e-9)  # the image centre
    assert err[1] == pytest.approx(2 * r * math.sin(d / 2), rel=1e-9)


def test_least_squares_recovers_a_point_from_exact_poses() -> None:
    """Equations (1)-(2) over three exact views give the point (12, -7, 0.5) back."""
    P = np.array([12.0, -7.0, 0.5])
    ATA, ATb = np.zeros((1, 3, 3)), np.zeros((1, 3))
    for x, y, yaw in ((0.0, 0.0, 0.0), (10.0, 5.0, 1.0), (20.0, -3.0, 2.5)):
        pose = Pose(x, y, 60.0, yaw)
        uv = Camera(INTR, pose).world_to_pixel(P[None])
        xn, yn = INTR.pixel_to_normalized(uv).T
        accumulate(
            ATA,
            ATb,
            np.array([0]),
            xn,
            yn,
            np.array([x]),
            np.array([y]),
            np.array([60.0]),
            np.array([yaw]),
        )
    assert np.allclose(solve_groups(ATA, ATb, 0.0)[0], P, atol=1e-6)


def test_ransac_pose_fit_recovers_the_pose_despite_outliers() -> None:
    """40 exact ground matches and 20 gross outliers: the pose comes back to 1e-6."""
    rng = np.random.default_rng(0)
    pose = Pose(5.0, 8.0, 61.0, 2.0)
    xn = rng.uniform(-0.6, 0.6, 60)
    yn = rng.uniform(-0.3, 0.3, 60)
    g = ground_points(xn, yn, pose)
    g[40:] += rng.uniform(-20, 20, (20, 2))
    fit = fit_nadir_pose(xn, yn, g, thresh_m=0.5, min_inliers=8)
    assert fit is not None
    got, mask, rms = fit
    assert mask[:40].all() and not mask[40:].any()
    assert (got.x_m, got.y_m, got.h_m) == pytest.approx((5.0, 8.0, 61.0), abs=1e-6)
    assert got.yaw_rad == pytest.approx(2.0, abs=1e-7)
    assert rms < 1e-6


def test_ground_points_agree_with_the_camera_model() -> None:
    """The similarity used by the fit is the camera's own pixel-to-ground map."""
    pose = Pose(-3.0, 4.0, 60.0, -1.2)
    uv = np.array([[10.0, 20.0], [600.0, 300.0], [320.0, 180.0]])
    xn, yn = INTR.pixel_to_normalized(uv).T
    assert np.allclose(ground_points(xn, yn, pose), Camera(INTR, pose).pixel_to_ground(uv))
