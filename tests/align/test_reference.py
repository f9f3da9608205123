"""Reference orthophotos: reading any GeoTIFF into the region frame, features, key-frame matches."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import rasterio
from affine import Affine

from skyquery.align.bias import AnchorOffset
from skyquery.align.keypoints import SiftExtractor, prepare
from skyquery.align.reference import (
    ReferenceFeatures,
    ReferenceMatcher,
    ReferenceParams,
    extract_features,
)
from skyquery.align.reference_io import file_sha256, load_reference, write_reference_geotiff
from skyquery.errors import ParamError, RasterError
from skyquery.geo.camera import Camera, Intrinsics, Pose
from skyquery.geo.crs import Region

REGION = Region("ref-test", -82.9988, 39.9612)
UTM17N = "EPSG:32617"


def _dots_image() -> tuple[np.ndarray, np.ndarray]:
    """A 400 x 300 px image at 0.25 m/px over x -50..50, y -37.5..37.5, dots at known places."""
    img = np.full((300, 400), 40, np.uint8)
    H = np.array([[4.0, 0.0, 200.0], [0.0, -4.0, 150.0], [0.0, 0.0, 1.0]])
    return img, H


def test_a_geotiff_in_utm_comes_back_in_the_region_frame(tmp_path: Path) -> None:
    """A bright square at a known local position is found there after UTM and back."""
    img, H = _dots_image()
    # Local (10, -5) is the continuous pixel (240, 170); an 8 x 8 px square centred on it.
    img[166:174, 236:244] = 250
    path = write_reference_geotiff(tmp_path / "r.tif", img, H, REGION, UTM17N, 0.25)
    with rasterio.open(path) as ds:
        assert ds.crs.to_epsg() == 32617 and ds.count == 4
    ref = load_reference(path, REGION)
    assert ref.resolution_m == pytest.approx(0.25, rel=0.02)
    ys, xs = np.nonzero(ref.gray > 150)
    cx, cy = ref.px_to_local([[xs.mean() + 0.5, ys.mean() + 0.5]])[0]
    assert (cx, cy) == pytest.approx((10.0, -5.0), abs=0.1)
    # The extent is the written one, grown by the turn between the UTM grid and the local
    # frame here (about 1.3 degrees: up to 2.5 m over 100 m).
    x0, y0, x1, y1 = ref.bounds_m
    assert x0 == pytest.approx(-50.0, abs=3.0) and x1 == pytest.approx(50.0, abs=3.0)
    assert y0 == pytest.approx(-37.5, abs=3.0) and y1 == pytest.approx(37.5, abs=3.0)
    assert ref.valid[150, 200] and not ref.valid[0, 0]  # the rotated corner is fill
    assert ref.sha256 == file_sha256(path)


def test_unreadable_references_are_one_line_errors(tmp_path: Path) -> None:
    """Missing files and GeoTIFFs without a CRS say what was expected."""
    with pytest.raises(RasterError, match=r"expected a reference GeoTIFF at .*nothing there"):
        load_reference(tmp_path / "none.tif", REGION)
    bare = tmp_path / "bare.tif"
    with rasterio.open(
        bare, "w", driver="GTiff", width=8, height=8, count=1, dtype="uint8",
        transform=Affine(1.0, 0.0, 0.0, 0.0, -1.0, 8.0),
    ) as ds:  # fmt: skip
        ds.write(np.zeros((1, 8, 8), np.uint8))
    with pytest.raises(RasterError, match="expected a georeferenced GeoTIFF with a CRS"):
        load_reference(bare, REGION)
    with pytest.raises(RasterError, match="resolution > 0"):
        load_reference(bare, REGION, resolution_m=0.0)


def test_the_satellite_geotiff_is_placed_but_covers_no_simulated_flight(
    shared_data: Path,
) -> None:
    """The 16-bit UTM 16N satellite image lands 700 km from the simulated city: outside."""
    path = shared_data / "imagery" / "satellite_geotiff" / "sample_geotiff.tif"
    ref = load_reference(path, REGION)
    x0, y0, x1, y1 = ref.bounds_m
    assert 400.0 < x1 - x0 < 500.0  # 900 px at 0.5 m
    assert math.hypot((x0 + x1) / 2, (y0 + y1) / 2) > 500_000.0
    assert ref.gray.max() > 200  # the 16-bit stretch fills the 8 bits
    feats = extract_features(ref)
    m = ReferenceMatcher(feats).match(_keypoints(), _PROC, Pose(0.0, 0.0, 60.0, 0.0))
    assert not m.ok and m.reason.startswith("reference: outside the reference")


_PROC = Intrinsics.from_fov(480, 270, 63.0)


def _keypoints():  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(0)
    img = (rng.random((270, 480)) * 255).astype(np.uint8)
    return SiftExtractor(300)(cv2.GaussianBlur(img, (5, 5), 1.5))


def _frame_of(ref_gray: np.ndarray, H_world_to_ref: np.ndarray, cam: Intrinsics, pose: Pose):  # type: ignore[no-untyped-def]
    """What a nadir camera at ``pose`` sees of the reference (a warp of it)."""
    H_img_to_world = Camera(cam, pose).H_img_to_world()
    # Continuous pixels on both sides: shift by half a pixel for OpenCV's index convention.
    T = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])
    M = np.linalg.inv(T) @ H_world_to_ref @ H_img_to_world @ T
    return cv2.warpPerspective(
        ref_gray, M, (cam.width_px, cam.height_px), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    )


@pytest.fixture(scope="module")
def webodm(shared_data: Path):  # type: ignore[no-untyped-def]
    """The WebODM fixture orthophoto (UTM 15N, 0.5 m/px), in a region at its centre."""
    path = shared_data / "imagery" / "webodm_fixtures" / "orthophoto.tif"
    region = Region("webodm", -91.9938128, 46.8426495)
    ref = load_reference(path, region)
    return ref, extract_features(ref, ReferenceParams(features_per_tile=3000))


def test_the_webodm_orthophoto_is_read_at_its_own_resolution(webodm) -> None:  # type: ignore[no-untyped-def]
    """The real 212 x 212 px, 0.5 m/px RGBA orthophoto: about 106 m square, data inside."""
    ref, feats = webodm
    assert ref.resolution_m == pytest.approx(0.5, rel=0.03)
    x0, y0, x1, y1 = ref.bounds_m
    assert x1 - x0 == pytest.approx(106.0, abs=3.0) and y1 - y0 == pytest.approx(106.0, abs=3.0)
    assert 0.3 < ref.valid.mean() < 1.0  # ODM leaves the corners transparent
    assert len(feats) > 200
    inside = feats.within(ref.bounds_m)
    assert len(inside) == len(feats)


def test_a_frame_of_the_real_orthophoto_matches_at_its_true_pose(webodm) -> None:  # type: ignore[no-untyped-def]
    """A camera view warped from the orthophoto is matched back to the pose it was made at."""
    ref, feats = webodm
    cam = Intrinsics.from_fov(320, 240, 63.0)
    x0, y0, x1, y1 = ref.bounds_m
    truth = Pose((x0 + x1) / 2 + 3.0, (y0 + y1) / 2 - 2.0, 70.0, 0.4)
    frame = _frame_of(ref.gray, ref.H_world_to_px(), cam, truth)
    kps = SiftExtractor(800)(prepare(frame, 1.0)).inside(320, 240, 6.0)
    telemetry = Pose(truth.x_m + 2.5, truth.y_m - 1.5, 70.0, truth.yaw_rad + math.radians(3.0))
    m = ReferenceMatcher(feats, ReferenceParams(min_inliers=12)).match(kps, cam, telemetry)
    assert m.ok, m.reason
    assert m.pose is not None
    assert (m.pose.x_m, m.pose.y_m) == pytest.approx((truth.x_m, truth.y_m), abs=0.25)
    assert m.pose.yaw_rad == pytest.approx(truth.yaw_rad, abs=math.radians(0.5))
    assert m.pose.h_m == pytest.approx(70.0, rel=0.02)
    # The same view with telemetry 20 m off: the match is found and refused.
    far = Pose(truth.x_m + 20.0, truth.y_m, 70.0, truth.yaw_rad)
    m = ReferenceMatcher(feats, ReferenceParams(min_inliers=12, search_margin_m=30.0)).match(
        kps, cam, far
    )
    assert not m.ok
    assert "from the telemetry (limit 8 m / 10 deg)" in m.reason


def test_features_are_found_by_window_and_checked() -> None:
    """``within`` returns exactly the features in the box; mismatched columns are refused."""
    xy = np.array([[0.0, 0.0], [5.0, 5.0], [10.0, -3.0], [-20.0, 4.0]])
    f = ReferenceFeatures(xy, np.zeros((4, 128), np.float32), (-30, -10, 30, 10), 0.2, "x")
    assert f.within((-1.0, -4.0, 11.0, 6.0)).tolist() == [0, 1, 2]
    assert f.within((100.0, 100.0, 101.0, 101.0)).tolist() == []
    with pytest.raises(ParamError, match="one descriptor per position, got 3 descriptors for 4"):
        ReferenceFeatures(xy, np.zeros((3, 128), np.float32), (0, 0, 1, 1), 0.2, "x")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"min_inliers": 3}, "min_inliers must be >= 4, got 3"),
        ({"ratio": 1.5}, r"ratio must be in \(0, 1\], got 1.5"),
        ({"weight": 0}, "weight must be an integer >= 1, got 0"),
        ({"max_dev_m": -1.0}, "max_dev_m must be a finite number > 0, got -1.0"),
        ({"tile_px": 32}, "tile_px must be >= 64, got 32"),
    ],
)
def test_reference_params_are_checked(kwargs: dict[str, float], message: str) -> None:
    """Each bad setting names itself, what was expected and what it got."""
    with pytest.raises(ParamError, match=message):
        ReferenceParams(**kwargs)  # type: ignore[arg-type]


def test_the_anchor_offset_smooths_and_ages_out() -> None:
    """Measurements are smoothed over smooth_s; past max_age_s the offset is not fresh."""
    a = AnchorOffset(max_age_s=5.0, smooth_s=2.0)
    assert not a.fresh(0.0) and a.value() == (0.0, 0.0, 0.0)
    a.update(0.0, (2.0, 0.0), 0.0)
    a.update(1.0, (4.0, 0.0), 0.0)  # half way after 1 s of a 2 s smoothing
    assert a.value()[0] == pytest.approx(3.0)
    a.update(2.0, (10.0, 0.0), 0.0, smooth=False)
    assert a.value()[0] == 10.0
    assert a.fresh(7.0) and not a.fresh(7.5)
