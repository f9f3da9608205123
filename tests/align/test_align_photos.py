"""Aligning real photos: the Toledo set (DJI FC350, EXIF GPS, no heading).

The expected values were read from the real photos: the lines 0079-0082 (flown west)
and 0083-0086 (flown east) of the lawn-mower pattern, the pair 0082/0083 across the
turn, and the consistency of the poses measured at the processing scales used here.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from skyquery.align.mosaic import render_mosaic
from skyquery.align.photo_types import PhotoAlignParams, PhotoSet
from skyquery.align.photos import (
    PhotoAlignment,
    align_loaded,
    consistency_m,
    exif_intrinsics,
    load_photos,
    match_pairs,
    photo_intrinsics,
    track_headings,
)
from skyquery.errors import ParamError
from skyquery.geo.camera import Pose

#: Two adjacent flight lines: 0079-0082 westward, then 0083-0086 eastward.
SUBSET = tuple(f"DJI_00{k}.JPG" for k in range(79, 87))


def _deg(a: float) -> float:
    return math.degrees(math.atan2(math.sin(a), math.cos(a)))


@pytest.fixture(scope="module")
def toledo(shared_data: Path) -> Path:
    """The Toledo photo folder."""
    return shared_data / "imagery" / "toledo_photos"


@pytest.fixture(scope="module")
def subset(
    toledo: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[PhotoSet, PhotoAlignment]:
    """The two lines, linked (not copied) into a folder, matched at 600 px and aligned."""
    d = tmp_path_factory.mktemp("toledo_subset")
    for name in SUBSET:
        (d / name).symlink_to(toledo / name)
    params = PhotoAlignParams(scale=0.25)
    photos = load_photos(d, params)
    pairs = match_pairs(photos, params)
    return photos, align_loaded(photos, pairs, params)


def test_fc350_focal_length_from_lens_and_sensor() -> None:
    """3.61 mm on a 6.17 mm wide sensor at 2400 px is fx = 1404.2 px (8.5 cm/px at 120 m)."""
    intr = photo_intrinsics(2400, 1800, 3.61, 6.17)
    assert intr.fx == pytest.approx(2400 * 3.61 / 6.17)
    assert intr.fx == pytest.approx(1404.214, abs=1e-3)
    assert 120.0 / intr.fx == pytest.approx(0.0855, abs=1e-4)


def test_exif_camera_of_a_real_photo(toledo: Path) -> None:
    """The FC350's EXIF (model, 3.61 mm, 2400x1800) gives the same camera."""
    intr = exif_intrinsics(toledo / "DJI_0063.JPG")
    assert (intr.width_px, intr.height_px) == (2400, 1800)
    assert intr.fx == pytest.approx(1404.214, abs=1e-3)


def test_track_headings_of_a_hand_made_lawn_mower() -> None:
    """East along y=0, a slow turn, then west: each photo takes its nearer-in-time leg."""
    xy = np.array([[0.0, 0.0], [40.0, 0.0], [80.0, 0.0], [80.0, 40.0], [40.0, 40.0]])
    t = np.array([0.0, 9.0, 18.0, 40.0, 49.0])
    assert np.degrees(track_headings(xy, t)) == pytest.approx([0.0, 0.0, 0.0, 180.0, 180.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"scale": 0.0}, r"scale must be a finite number > 0, got 0\.0"),
        ({"scale": 1.5}, r"scale must be in \(0, 1\], got 1\.5"),
        ({"ratio": 1.0}, r"ratio must be in \(0, 1\), got 1\.0"),
        ({"min_inliers": 2}, r"min_inliers must be an integer >= 4, got 2"),
        ({"gps_sigma_m": float("nan")}, r"gps_sigma_m must be a finite number > 0"),
    ],
)
def test_photo_align_params_reject(kwargs: dict[str, float], match: str) -> None:
    """Invalid settings fail eagerly, naming the field and the value."""
    with pytest.raises(ParamError, match=match):
        PhotoAlignParams(**kwargs)  # type: ignore[arg-type]


def test_pairs_across_the_turn_are_rotated_180_degrees(
    subset: tuple[PhotoSet, PhotoAlignment],
) -> None:
    """Same-line pairs match with ~0 deg relative rotation, 0082/0083 with ~180 deg."""
    photos, al = subset
    rot = {(photos.files[p.i], photos.files[p.j]): _deg(p.rot_rad) for p in al.pairs}
    assert abs(rot[("DJI_0080.JPG", "DJI_0081.JPG")]) < 4.0
    assert abs(rot[("DJI_0084.JPG", "DJI_0085.JPG")]) < 4.0
    assert abs(abs(rot[("DJI_0082.JPG", "DJI_0083.JPG")]) - 180.0) < 4.0
    # The "400-570 inliers" between consecutive photos is at full size; at 600 px
    # consecutive photos on a line still share hundreds.
    n = {(photos.files[p.i], photos.files[p.j]): len(p) for p in al.pairs}
    assert n[("DJI_0080.JPG", "DJI_0081.JPG")] > 150


def test_headings_follow_the_track_and_lines_are_180_apart(
    subset: tuple[PhotoSet, PhotoAlignment],
) -> None:
    """Line 1 heads west (~180 deg), line 2 east (~0 deg), each along its track."""
    _, al = subset
    h = al.headings
    yaw = np.array([_deg(p.yaw_rad) for p in al.poses])
    track = np.degrees(h.track_rad)
    # Along the track modulo 180 deg (the track is only as good as the GPS over a 40 m
    # leg: measured up to 6.5 deg off), and not flipped: these lines fly nose first.
    dev = (yaw - track + 90.0) % 180.0 - 90.0
    assert np.all(np.abs(dev) < 8.0)
    assert not np.any(h.flipped)
    assert np.all(np.abs(np.abs(yaw[:4]) - 180.0) < 3.0)
    assert np.all(np.abs(yaw[4:]) < 3.0)
    between = abs(_deg(math.radians(float(np.mean(yaw[4:]) - np.mean(np.abs(yaw[:4]))))))
    assert abs(between - 180.0) < 4.0


def test_consistency_ours_beats_direct_georef(subset: tuple[PhotoSet, PhotoAlignment]) -> None:
    """A feature seen twice lands < 1 m apart with ours (measured 0.46), 5.6 m with DirectGeoRef."""
    _, al = subset
    ours = consistency_m(al.pairs, al.intrinsics, al.poses)
    direct = consistency_m(al.pairs, al.direct_intrinsics, al.direct_poses)
    assert len(ours) == len(direct) > 2000
    assert np.median(ours) < 1.0
    assert np.percentile(ours, 90) < 2.0
    assert np.median(direct) > 3.0
    assert np.median(ours) < 0.25 * np.median(direct)


def test_consistency_holds_on_held_out_pairs(subset: tuple[PhotoSet, PhotoAlignment]) -> None:
    """Fitted on every other pair, ours stays < 1 m (measured 0.53) on pairs it never saw."""
    photos, al = subset
    fit = align_loaded(photos, al.pairs[::2], PhotoAlignParams(scale=0.25))
    held = al.pairs[1::2]
    ours = consistency_m(held, fit.intrinsics, fit.poses)
    direct = consistency_m(held, fit.direct_intrinsics, fit.direct_poses)
    assert np.median(ours) < 1.0
    assert np.median(ours) < 0.25 * np.median(direct)


def test_scale_and_lens_from_the_matches(subset: tuple[PhotoSet, PhotoAlignment]) -> None:
    """The matches confirm fx within 5 % and find the FC350's barrel distortion (k1 < 0)."""
    _, al = subset
    assert 0.97 < al.fx_scale < 1.05
    assert -0.2 < al.intrinsics.dist[0] < -0.05
    assert all(q == 1.0 or r == "ok" for q, r in zip(al.quality, al.reason, strict=True))


def test_mosaic_of_a_hand_made_pose() -> None:
    """A 40x30 px photo at 10 m with fx=40 heading north covers 10x7.5 m, north up."""
    img = np.zeros((30, 40, 3), dtype=np.uint8)
    img[:15] = 200  # the top half of the image is bright: north of the camera
    intr = photo_intrinsics(40, 30, 1.0, 1.0)  # fx = 40 px
    mosaic, bounds = render_mosaic([img], intr, [Pose(0.0, 0.0, 10.0, math.pi / 2)], 0.25)
    assert bounds == pytest.approx((-5.0, -3.75, 5.0, 3.75))
    assert mosaic.shape == (30, 40, 3)
    assert mosaic[:14, :, 0].min() == 200
    assert mosaic[16:, :, 0].max() == 0


def test_cli_aligns_the_toledo_photos(toledo: Path, tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    """``align --photos`` writes 16 frames, two mosaics and a consistency table."""
    out = tmp_path / "toledo-align"
    code, stdout, _ = cli("align", "--photos", toledo, "--scale", "0.125", "--out", out)
    assert code == 0
    with open(out / "frames.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 16
    assert [r["frame_idx"] for r in rows] == [str(k) for k in range(16)]
    assert {r["method"] for r in rows} == {"photos"}
    assert all(r["footprint_wkt"].startswith("POLYGON") for r in rows)
    for name in ("mosaic_ours.png", "mosaic_direct.png"):
        with Image.open(out / name) as im:
            assert im.width > 500 and im.height > 500
    rep = json.loads((out / "consistency.json").read_text(encoding="utf-8"))
    assert rep["files"][0] == "DJI_0063.JPG"  # frames.csv row k is photo files[k]
    c = rep["consistency"]
    assert c["ours"]["median_m"] < 1.0 < 3.0 < c["direct"]["median_m"]
    # DJI_0063 flies east in the track, but the images show it facing west.
    assert rep["headings_deg"]["flipped"][0] is True
    assert abs(abs(rep["headings_deg"]["refined"][0]) - 180.0) < 5.0
    assert "ours" in stdout and "direct" in stdout


def test_cli_photos_without_gps_is_one_line_error(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    """A folder of JPEGs without EXIF GPS exits 2 with one ``error:`` line."""
    Image.new("RGB", (64, 48), (90, 120, 60)).save(tmp_path / "no_gps.jpg")
    code, _, stderr = cli("align", "--photos", tmp_path, "--out", tmp_path / "out")
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("error: ")
    assert "expected photos with an EXIF GPS position and time, found none" in lines[0]


@pytest.mark.parametrize("as_file", [False, True])
def test_cli_one_photo_is_one_line_error(toledo: Path, tmp_path: Path, cli, as_file: bool) -> None:  # type: ignore[no-untyped-def]
    """One geotagged photo (in a folder, or the file itself): exit 2, one line, no output."""
    d = tmp_path / "one"
    d.mkdir()
    (d / "DJI_0079.JPG").symlink_to(toledo / "DJI_0079.JPG")
    src = d / "DJI_0079.JPG" if as_file else d
    out = tmp_path / "out"
    code, stdout, stderr = cli("align", "--photos", src, "--out", out)
    assert code == 2 and stdout == ""
    assert stderr == (
        f"error: expected at least 2 geotagged photos in {src} (photos are aligned by "
        "matching them with each other), got 1\n"
    )
    assert not out.exists()


def test_cli_photos_that_do_not_overlap_is_one_line_error(
    toledo: Path, tmp_path: Path, cli
) -> None:  # type: ignore[no-untyped-def]
    """Two photos from opposite ends of the survey share nothing: exit 2, no NaN report."""
    d = tmp_path / "two"
    d.mkdir()
    for name in ("DJI_0063.JPG", "DJI_0104.JPG"):
        (d / name).symlink_to(toledo / name)
    out = tmp_path / "out"
    code, stdout, stderr = cli("align", "--photos", d, "--scale", "0.125", "--out", out)
    assert code == 2 and stdout == ""
    assert (
        stderr == f"error: expected overlapping photos in {d}, got no matched pair among 2 photos\n"
    )
    assert not out.exists()


def test_annotated_mosaic_has_title_scale_bar_and_north_arrow() -> None:
    """400 px at 0.5 m: a 50 m bar of exactly 100 px; title and arrow; the middle untouched."""
    from skyquery.align.mosaic import annotate_mosaic, nice_length_m, scale_bar_px

    assert scale_bar_px(400, 0.5) == (50.0, 100)  # a quarter is 50 m: 1, 2 or 5 x 10^k
    assert (nice_length_m(99.0), nice_length_m(1.0), nice_length_m(0.07)) == (50.0, 1.0, 0.05)
    img = np.full((300, 400, 3), 100, dtype=np.uint8)
    out = annotate_mosaic(img, 0.5, "test mosaic")
    assert out.shape == img.shape and img.max() == 100  # a copy; the input is unchanged
    white = np.all(out == 255, axis=2)
    bottom = white[-20:]
    row = bottom[int(np.argmax(bottom.sum(axis=1)))]
    cols = np.flatnonzero(row)
    assert len(cols) == 100 and cols[-1] - cols[0] == 99  # one unbroken 100 px bar
    assert white[:20, :200].any()  # the title, top left
    assert white[20:80, 340:].any()  # the north arrow, top right, below the title band
    assert np.all(out[100:200, 100:300] == 100)  # the ground in the middle is not drawn on
