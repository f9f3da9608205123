"""Tests for the landing pad: cv2.aruco finds its marker where the camera model puts it."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from skyquery.geo.camera import Pose
from skyquery.sim.render import Renderer, RenderParams, paper_camera
from skyquery.sim.world import World, WorldParams


@pytest.fixture(scope="module")
def renderer() -> Renderer:
    """The paper's 1080p camera with sensor effects over the city of seed 3."""
    return Renderer(World(WorldParams(seed=3)), paper_camera(), RenderParams(seed=4))


# Altitude, offset from the pad (m) and yaw. At 2 m the frame is 2.45 x 1.38 m, so the 1 m
# marker fits only near the centre and with the frame's axes within about 20 degrees of it.
POSES = [
    (60.0, (7.0, -4.0), 0.4),
    (20.0, (2.0, 1.5), 2.0),
    (5.0, (0.4, -0.2), -1.0),
    (2.0, (0.05, 0.03), 0.25),
    (2.0, (0.1, -0.1), 1.45),
]


@pytest.mark.parametrize(("alt_m", "offset_m", "yaw_rad"), POSES)
def test_aruco_detects_the_pad_marker_at_its_projected_centre(
    renderer: Renderer, alt_m: float, offset_m: tuple[float, float], yaw_rad: float
) -> None:
    """The marker (id 0) is found once, its centre within 1.5 px of the projected pad centre."""
    w = renderer.world
    px, py = w.pad_center_m
    pose = Pose(px + offset_m[0], py + offset_m[1], alt_m, yaw_rad)
    gray = cv2.cvtColor(renderer.render(pose, t_s=12.0, frame_idx=7), cv2.COLOR_RGB2GRAY)
    det = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(w.aruco_dict), cv2.aruco.DetectorParameters()
    )
    corners, ids, _ = det.detectMarkers(gray)
    assert ids is not None and ids.ravel().tolist() == [w.aruco_id]
    # cv2 reports index coordinates; the camera model's pixel centres are index + 0.5.
    found = corners[0][0].mean(axis=0) + 0.5
    expected = renderer.camera(pose).ground_to_pixel([[px, py]])[0]
    assert float(np.hypot(*(found - expected))) < 1.5
    side_px = float(np.linalg.norm(corners[0][0][0] - corners[0][0][1]))
    gsd = renderer.camera(pose).ground_sample_distance_m()
    # Without corner refinement the detector puts corners up to ~1 px inside a 26 px marker.
    assert side_px == pytest.approx(w.aruco_side_m / gsd, rel=0.08)
