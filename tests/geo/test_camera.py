"""Tests for the camera model: intrinsics, pixel <-> ground, footprints, conventions."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skyquery.errors import GeoError
from skyquery.geo.camera import Camera, Intrinsics, Pose, image_border_px

PAPER = Intrinsics.from_fov(1920, 1080, 63.0)
NORTH = math.pi / 2  # heading of a drone whose DJI yaw is 0 deg


def test_footprint_width_hand_computed() -> None:
    """At 60 m with fov_x 63 deg the ground width is 2*60*tan(31.5 deg) = 73.5 m."""
    fp = Camera(PAPER, Pose(0.0, 0.0, 60.0, NORTH)).footprint()
    xmin, ymin, xmax, ymax = fp.bounds
    assert xmax - xmin == pytest.approx(2 * 60 * math.tan(math.radians(31.5)), abs=1e-9)
    assert round(xmax - xmin, 1) == 73.5
    assert ymax - ymin == pytest.approx(73.5 * 1080 / 1920, rel=1e-3)
    assert fp.area == pytest.approx((xmax - xmin) * (ymax - ymin), rel=1e-9)


def test_heading_north_sees_north_at_top() -> None:
    """DJI yaw 0 deg: a point north of the drone is above the centre, east is to the right."""
    cam = Camera(PAPER, Pose(100.0, 200.0, 60.0, NORTH))
    uv = cam.ground_to_pixel([[100.0, 210.0], [110.0, 200.0]])
    assert uv[0, 0] == pytest.approx(960.0) and uv[0, 1] < 540.0
    assert uv[1, 0] > 960.0 and uv[1, 1] == pytest.approx(540.0)


def test_heading_east_sees_east_at_top() -> None:
    """DJI yaw 90 deg (heading east): east is at the top, south on the right."""
    cam = Camera(PAPER, Pose(0.0, 0.0, 60.0, 0.0))
    uv = cam.ground_to_pixel([[10.0, 0.0], [0.0, -10.0]])
    assert uv[0, 1] < 540.0 and uv[0, 0] == pytest.approx(960.0)
    assert uv[1, 0] > 960.0 and uv[1, 1] == pytest.approx(540.0)


def test_paper_angle_formula_agrees() -> None:
    """theta_x = arctan(x * tan(fov_x/2) / (W/2)) equals the model's ray angle."""
    u = np.array([0.0, 100.0, 960.0, 1500.0, 1920.0])
    uv = np.column_stack([u, np.full(5, 300.0)])
    theta_x, theta_y = PAPER.pixel_angles(uv)
    x = u - 960.0
    expected = np.arctan(x * math.tan(math.radians(31.5)) / 960.0)
    np.testing.assert_allclose(theta_x, expected, atol=1e-12)
    # Square pixels: the vertical angle uses the same focal length.
    np.testing.assert_allclose(
        theta_y, np.arctan((300.0 - 540.0) * math.tan(math.radians(31.5)) / 960.0)
    )
    # And the ground offset of a nadir camera is h * tan(theta).
    cam = Camera(PAPER, Pose(0.0, 0.0, 60.0, NORTH))
    g = cam.pixel_to_ground(uv)
    np.testing.assert_allclose(g[:, 0], 60.0 * np.tan(theta_x), atol=1e-9)


poses = st.builds(
    Pose,
    st.floats(-500, 500),
    st.floats(-500, 500),
    st.floats(5, 150),
    st.floats(-math.pi, math.pi),
    st.floats(-0.3, 0.3),
    st.floats(-0.3, 0.3),
)


@settings(max_examples=200, deadline=None)
@given(poses, st.floats(0, 1920), st.floats(0, 1080))
def test_round_trip_pixel_world_pixel(pose: Pose, u: float, v: float) -> None:
    """pixel -> ground -> pixel returns the same pixel within 1e-6 px (ideal lens)."""
    cam = Camera(PAPER, pose)
    uv = np.array([[u, v]])
    back = cam.ground_to_pixel(cam.pixel_to_ground(uv))
    assert np.max(np.abs(back - uv)) < 1e-6


@settings(max_examples=100, deadline=None)
@given(poses, st.floats(0, 1280), st.floats(0, 720))
def test_round_trip_with_distortion(shared_data: Path, pose: Pose, u: float, v: float) -> None:
    """With the real DJI Mini SE calibration, pixel -> ground -> pixel is within 1e-6 px."""
    intr = Intrinsics.from_opencv_yaml(
        shared_data / "telemetry/aruco_landing/calibration/dji-mini-se-1280x720.yml"
    )
    cam = Camera(intr, pose)
    uv = np.array([[u, v]])
    back = cam.ground_to_pixel(cam.pixel_to_ground(uv))
    assert np.max(np.abs(back - uv)) < 1e-6


def test_opencv_calibration_values(shared_data: Path) -> None:
    """The calibration file's K and distortion are read, with the half-pixel shift."""
    intr = Intrinsics.from_opencv_yaml(
        shared_data / "telemetry/aruco_landing/calibration/dji-mini-se-1280x720.yml"
    )
    assert (intr.width_px, intr.height_px) == (1280, 720)
    assert intr.fx == pytest.approx(1.0095704757390205e03)
    assert intr.fy == pytest.approx(1.0114414327487788e03)
    assert intr.cx == pytest.approx(6.2537194135269283e02 + 0.5)
    assert intr.cy == pytest.approx(3.7032175215787225e02 + 0.5)
    assert intr.dist[0] == pytest.approx(1.3335449381174928e-02)
    assert intr.dist[4] == pytest.approx(-4.7797052205165239e-02)
    # fov_x = 2 atan(640 / fx) = 64.76 deg for this camera.
    assert intr.fov_x_deg == pytest.approx(math.degrees(2 * math.atan(640 / 1009.5704757390205)))


def test_distortion_matches_opencv(shared_data: Path) -> None:
    """Our distortion equals cv2.projectPoints on the same points (OpenCV pixel convention)."""
    import cv2

    intr = Intrinsics.from_opencv_yaml(
        shared_data / "telemetry/aruco_landing/calibration/dji-mini-se-1280x720.yml"
    )
    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.6, 0.6, size=(20, 2))
    ours = intr.normalized_to_pixel(xy)
    K_cv = intr.K.copy()
    K_cv[0, 2] -= 0.5
    K_cv[1, 2] -= 0.5
    obj = np.column_stack([xy, np.ones(20)]).reshape(-1, 1, 3)
    ref, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), K_cv, intr.dist)
    np.testing.assert_allclose(ours, ref.reshape(-1, 2) + 0.5, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(
    st.builds(
        Pose, st.floats(-100, 100), st.floats(-100, 100), st.floats(10, 120), st.floats(-3.1, 3.1)
    )
)
def test_homography_equals_ray_intersection(pose: Pose) -> None:
    """H_img_to_world maps pixels to the same ground points as the ray intersection."""
    cam = Camera(PAPER, pose)
    uv = np.array([[0.0, 0.0], [1920.0, 0.0], [960.0, 540.0], [123.0, 987.0]])
    H = cam.H_img_to_world()
    p = np.column_stack([uv, np.ones(4)]) @ H.T
    np.testing.assert_allclose(p[:, :2] / p[:, 2:], cam.pixel_to_ground(uv), atol=1e-6)
    assert H[2, 2] == pytest.approx(1.0)


def test_footprint_tilted_forward_reaches_further_ahead() -> None:
    """Pitching forward moves the footprint ahead of the drone along its heading."""
    level = Camera(PAPER, Pose(0.0, 0.0, 60.0, NORTH)).footprint()
    tilted = Camera(PAPER, Pose(0.0, 0.0, 60.0, NORTH, pitch_rad=math.radians(20))).footprint()
    assert tilted.centroid.y > level.centroid.y + 15.0
    assert abs(tilted.centroid.x) < 1e-6
    # The far edge is at h * tan(20 deg + half the vertical fov).
    half_v = math.atan(540 / PAPER.fx)
    assert tilted.bounds[3] == pytest.approx(60 * math.tan(math.radians(20) + half_v), rel=1e-9)


def test_footprint_past_horizon_raises() -> None:
    """A camera tilted so far that it sees the horizon has no bounded footprint."""
    cam = Camera(PAPER, Pose(0.0, 0.0, 60.0, NORTH, pitch_rad=math.radians(75)))
    with pytest.raises(GeoError, match="reaches the horizon"):
        cam.footprint()


def test_ground_sample_distance() -> None:
    """At 60 m the paper's camera resolves 73.5 m / 1920 px = 3.83 cm per pixel."""
    gsd = Camera(PAPER, Pose(0.0, 0.0, 60.0, 0.0)).ground_sample_distance_m()
    assert gsd == pytest.approx(2 * 60 * math.tan(math.radians(31.5)) / 1920, rel=1e-6)


def test_scaled_intrinsics_keep_fov() -> None:
    """Processing at half resolution keeps the field of view and halves the focal length."""
    half = PAPER.scaled(0.5)
    assert (half.width_px, half.height_px) == (960, 540)
    assert half.fov_x_deg == pytest.approx(63.0)
    assert half.fx == pytest.approx(PAPER.fx / 2)


def test_dict_round_trip() -> None:
    """flight.json's camera object round-trips, as fov for ideal cameras and K otherwise."""
    assert PAPER.to_dict() == {"width": 1920, "height": 1080, "fov_x_deg": pytest.approx(63.0)}
    again = Intrinsics.from_dict(PAPER.to_dict())
    np.testing.assert_allclose(again.K, PAPER.K)
    K = np.array([[1000.0, 0, 640], [0, 1001.0, 360], [0, 0, 1]])
    odd = Intrinsics(1280, 720, K, np.array([0.01, 0, 0, 0, 0]))
    assert "K" in odd.to_dict()
    np.testing.assert_allclose(Intrinsics.from_dict(odd.to_dict()).dist, odd.dist)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Intrinsics.from_fov(1920, 1080, 0.0), r"fov_x_deg must be in \(0, 180\), got 0.0"),
        (lambda: Intrinsics.from_fov(0, 1080, 60.0), r"image size must be positive, got 0x1080"),
        (lambda: Intrinsics(10, 10, np.eye(2)), r"finite 3x3 matrix, got shape \(2, 2\)"),
        (lambda: Intrinsics.from_dict({"width": 10, "height": 10}), r"needs 'fov_x_deg' or 'K'"),
        (lambda: Intrinsics.from_dict({"fov_x_deg": 60}), r"integer 'width' and 'height'"),
        (lambda: Pose(0.0, 0.0, -5.0, 0.0), r"h_m > 0\), got -5.0"),
        (lambda: Pose(0.0, float("nan"), 50.0, 0.0), r"pose values must be finite"),
        (
            lambda: Intrinsics.from_opencv_yaml("/nonexistent.yml"),
            r"/nonexistent.yml does not exist",
        ),
    ],
)
def test_bad_camera_input(make, match: str) -> None:  # type: ignore[no-untyped-def]
    """Bad intrinsics and poses are rejected with a message naming the bad value."""
    with pytest.raises(GeoError, match=match):
        make()


def test_image_border_is_clockwise_and_closed_on_corners() -> None:
    """The border samples start at the top-left corner and include all four corners."""
    b = image_border_px(100, 50, 4)
    corners = {(0.0, 0.0), (100.0, 0.0), (100.0, 50.0), (0.0, 50.0)}
    assert corners <= {tuple(p) for p in b.tolist()}
    assert tuple(b[0]) == (0.0, 0.0) and len(b) == 16
