"""Marker detection: the pad's offset from rendered and real-imagery frames, against truth."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.fleet.aruco import PAD_MARKER, MarkerSpec, detect_marker
from skyquery.fleet.downcam import DownwardCamera
from skyquery.geo.camera import Intrinsics
from skyquery.sim.world import World, WorldParams


@pytest.fixture(scope="module")
def downcam() -> DownwardCamera:
    """The simulator's world (seed 3) and the default downward camera."""
    return DownwardCamera(World(WorldParams(seed=3)))


@pytest.mark.parametrize(
    ("dx_m", "dy_m", "alt_m", "yaw_rad"),
    [(1.5, -1.0, 10.0, 1.0), (-2.0, 1.3, 8.0, -2.0), (0.3, 0.2, 3.0, 0.5), (3.0, 3.0, 15.0, 0.0)],
)
def test_offset_from_rendered_frame(
    downcam: DownwardCamera, dx_m: float, dy_m: float, alt_m: float, yaw_rad: float
) -> None:
    """From a true pose beside the pad, the offset is the pad minus the pose, within 2 cm."""
    px, py = downcam.world.pad_center_m
    x, y = px + dx_m, py + dy_m
    img = downcam.frame(x, y, alt_m, yaw_rad)
    fix = detect_marker(img, downcam.camera(x, y, alt_m, yaw_rad), alt_m)
    assert fix is not None and fix.marker_id == PAD_MARKER.marker_id
    assert fix.east_m == pytest.approx(-dx_m, abs=0.02)
    assert fix.north_m == pytest.approx(-dy_m, abs=0.02)
    # The body frame is the same offset turned by the heading.
    fwd = -dx_m * math.cos(yaw_rad) - dy_m * math.sin(yaw_rad)
    right = -dx_m * math.sin(yaw_rad) + dy_m * math.cos(yaw_rad)
    assert fix.forward_m == pytest.approx(fwd, abs=0.02)
    assert fix.right_m == pytest.approx(right, abs=0.02)
    # The marker's size alone gives the range within 3 %.
    true_range = math.sqrt(dx_m**2 + dy_m**2 + alt_m**2)
    assert fix.range_pnp_m == pytest.approx(true_range, rel=0.03)
    assert fix.distance_m == pytest.approx(true_range, rel=0.005)


def test_landing_target_angles(downcam: DownwardCamera) -> None:
    """angle_x/angle_y are the angles of the pad's true centre in the camera, within 0.1 deg."""
    px, py = downcam.world.pad_center_m
    x, y, alt, yaw = px - 1.2, py + 0.7, 6.0, 2.2
    cam = downcam.camera(x, y, alt, yaw)
    fix = detect_marker(downcam.frame(x, y, alt, yaw), cam, alt)
    assert fix is not None
    ax, ay = cam.intrinsics.pixel_angles(cam.ground_to_pixel([[px, py]]))
    assert fix.angle_x_rad == pytest.approx(float(ax[0]), abs=math.radians(0.1))
    assert fix.angle_y_rad == pytest.approx(float(ay[0]), abs=math.radians(0.1))
    # The angular extents are those of the true corners.
    h = PAD_MARKER.side_m / 2
    corners = [[px - h, py + h], [px + h, py + h], [px + h, py - h], [px - h, py - h]]
    cx, cy = cam.intrinsics.pixel_angles(cam.ground_to_pixel(corners))
    assert fix.size_x_rad == pytest.approx(float(np.ptp(cx)), abs=math.radians(0.2))
    assert fix.size_y_rad == pytest.approx(float(np.ptp(cy)), abs=math.radians(0.2))


def test_bare_intrinsics_mean_north_up(downcam: DownwardCamera) -> None:
    """Without a pose the camera is taken as heading north: east is image right."""
    px, py = downcam.world.pad_center_m
    img = downcam.frame(px - 1.0, py - 2.0, 9.0, math.pi / 2)
    fix = detect_marker(img, downcam.intrinsics, 9.0)
    assert fix is not None
    assert fix.offset_m == pytest.approx((1.0, 2.0), abs=0.03)


def test_no_marker_and_other_marker(downcam: DownwardCamera) -> None:
    """Away from the pad, or looking for another id, there is no fix."""
    px, py = downcam.world.pad_center_m
    away = downcam.frame(px + 40.0, py, 10.0, 0.0)
    assert detect_marker(away, downcam.camera(px + 40.0, py, 10.0, 0.0), 10.0) is None
    over = downcam.frame(px, py, 10.0, 0.0)
    other = MarkerSpec(PAD_MARKER.dictionary, 7, PAD_MARKER.side_m)
    assert detect_marker(over, downcam.camera(px, py, 10.0, 0.0), 10.0, other) is None


@pytest.mark.parametrize(
    ("image", "alt_m", "match"),
    [
        (np.zeros((480, 640, 3), np.float32), 10.0, "8-bit .* got dtype float32"),
        (np.zeros((480, 640, 4), np.uint8), 10.0, r"got dtype uint8 and shape \(480, 640, 4\)"),
        (np.zeros((240, 320, 3), np.uint8), 10.0, "a 640x480 frame for this camera, got 320x240"),
        (np.zeros((480, 640), np.uint8), 0.0, "altitude alt_m > 0, got 0.0"),
        (np.zeros((480, 640), np.uint8), math.nan, "altitude alt_m > 0, got nan"),
    ],
)
def test_bad_frames(image: np.ndarray, alt_m: float, match: str) -> None:
    """A frame of the wrong type or size, or a bad altitude, is refused with what it got."""
    with pytest.raises(ParamError, match=match):
        detect_marker(image, Intrinsics.from_fov(640, 480, 90.0), alt_m)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((cv2.aruco.DICT_4X4_50, 50, 1.0), r"marker_id must be in \[0, 50\)"),
        ((cv2.aruco.DICT_4X4_50, 0, 0.0), "side_m must be > 0, got 0.0"),
        ((9999, 0, 1.0), r"dictionary constant \(cv2.aruco.DICT_\*\), got 9999"),
    ],
)
def test_bad_marker_spec(args: tuple[int, int, float], match: str) -> None:
    """An id outside the dictionary, a zero size or an unknown dictionary is refused."""
    with pytest.raises(ParamError, match=match):
        MarkerSpec(*args)


@pytest.mark.shared_data
def test_real_imagery_detection_at_10_m(shared_data: Path) -> None:
    """Real markers warped into real photos from 10 m (tilt, blur, low light, noise, JPEG,
    the DJI Mini SE's lens): at least 9 of 10 found, each within 5 cm of the true offset."""
    # By path: ``fleet`` may name bench/fleet.py when a bench test put bench/ on sys.path.
    spec = importlib.util.spec_from_file_location(
        "_aruco_rig", Path(__file__).with_name("_aruco_rig.py")
    )
    assert spec is not None and spec.loader is not None
    rig_mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("_aruco_rig", rig_mod)
    spec.loader.exec_module(rig_mod)
    rig = rig_mod.Rig(shared_data)
    rng = np.random.default_rng(2026)
    errors = []
    for _ in range(10):
        s = rig.sample(10.0, rng)
        fix = detect_marker(s.image_bgr, s.camera, s.alt_m, s.spec)
        if fix is not None:
            errors.append(math.hypot(fix.east_m - s.true_east_m, fix.north_m - s.true_north_m))
    assert len(errors) >= 9
    assert max(errors) < 0.05
