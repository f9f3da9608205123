"""Tests for the position-seeded texture and its SIFT-matchable structure."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from skyquery.geo.camera import Pose
from skyquery.sim.render import Renderer, RenderParams, paper_camera
from skyquery.sim.texture import fbm, grain, value_noise
from skyquery.sim.world import World, WorldParams


def test_value_noise_windows_agree_where_they_overlap() -> None:
    """A noise window equals the matching slice of a larger window (tiles agree)."""
    big = value_noise(-40, 100, 300, 200, 16, salt=5)
    small = value_noise(10, 130, 64, 50, 16, salt=5)
    np.testing.assert_array_equal(small, big[30:80, 50:114])
    f_big = fbm(0, 0, 128, 128, (32, 8), salt=9)
    np.testing.assert_array_equal(fbm(64, 32, 32, 32, (32, 8), salt=9), f_big[32:64, 64:96])
    np.testing.assert_array_equal(grain(3, 4, 5, 6, 1), grain(0, 0, 10, 10, 1)[4:10, 3:8])


def test_value_noise_is_smooth_and_in_range() -> None:
    """Value noise stays in [0, 1) and neighbouring pixels differ by at most 1.5/cell."""
    n = value_noise(0, 0, 256, 256, 32, salt=1)
    assert float(n.min()) >= 0.0 and float(n.max()) < 1.0
    assert float(np.abs(np.diff(n, axis=1)).max()) <= 1.5 / 32 + 1e-6


@pytest.fixture(scope="module")
def world() -> World:
    """The procedural city of seed 3."""
    return World(WorldParams(seed=3))


def test_sift_finds_many_keypoints_on_a_tile(world: World) -> None:
    """SIFT finds hundreds of keypoints on one 512 px tile of a parking lot."""
    x, y = world.plan.lots[0].centroid.coords[0]
    u, v, _ = world.H_world_to_level_px(0) @ [x, y, 1.0]
    tile = world.tile(0, int(u // 512), int(v // 512))
    kp = cv2.SIFT_create().detect(cv2.cvtColor(tile, cv2.COLOR_RGB2GRAY), None)
    assert len(kp) > 200  # 272 for this tile; a flat-colour tile gives 0


def test_overlapping_renders_match_with_the_true_homography(world: World) -> None:
    """SIFT + RANSAC between two noisy overlapping frames recovers the camera model's H."""
    intr = paper_camera(0.25)  # 480 x 270
    x, y = world.plan.lots[0].centroid.coords[0]
    p1 = Pose(x, y, 15.0, 0.3)
    p2 = Pose(x + 3.0, y - 1.5, 15.0, 0.3 + math.radians(20))
    r1 = Renderer(world, intr, RenderParams(seed=1))
    r2 = Renderer(world, intr, RenderParams(seed=2))
    a = cv2.cvtColor(r1.render(p1, t_s=0.0), cv2.COLOR_RGB2GRAY)
    b = cv2.cvtColor(r2.render(p2, t_s=30.0), cv2.COLOR_RGB2GRAY)
    sift = cv2.SIFT_create()
    ka, da = sift.detectAndCompute(a, None)
    kb, db = sift.detectAndCompute(b, None)
    pairs = cv2.BFMatcher().knnMatch(da, db, k=2)
    good = [m for m, n in pairs if m.distance < 0.75 * n.distance]
    assert len(good) > 60
    pa = np.float32([ka[m.queryIdx].pt for m in good])
    pb = np.float32([kb[m.trainIdx].pt for m in good])
    H_est, inl = cv2.findHomography(pa, pb, cv2.RANSAC, 2.0)
    assert int(inl.sum()) > 50
    # The model's H in cv2's pixel-index convention (continuous = index + 0.5).
    H_true = r2.camera(p2).H_world_to_img() @ r1.camera(p1).H_img_to_world()
    c = np.array([[100.0, 60.0], [380.0, 60.0], [380.0, 210.0], [100.0, 210.0]])
    est = cv2.perspectiveTransform(c[None].astype(np.float64) - 0.5, H_est)[0] + 0.5
    true = cv2.perspectiveTransform(c[None], H_true)[0]
    assert float(np.abs(est - true).max()) < 1.5
