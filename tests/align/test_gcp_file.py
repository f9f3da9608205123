"""gcp_list.txt (OpenDroneMap's format): the CRS line, rows, labels, skipped rows, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pyproj import Transformer

from skyquery.align.gcp_file import (
    Gcp,
    GcpFileError,
    GcpList,
    parse_crs,
    parse_image_name,
    read_gcp_list,
    utm_crs_text,
    write_gcp_list,
)
from skyquery.geo.crs import Region

#: Toledo, Ohio (UTM zone 17N), where the real photos were taken.
REGION = Region("toledo", -83.5970, 41.6528)


def _utm17(x_m: float, y_m: float) -> tuple[float, float]:
    """A region-frame point in UTM 17N, through pyproj (the file's coordinates)."""
    t = Transformer.from_crs(REGION.crs, "EPSG:32617", always_xy=True)
    e, n = t.transform(x_m, y_m)
    return float(e), float(n)


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "gcp_list.txt"
    p.write_text(text, encoding="utf-8")
    return p


@pytest.mark.parametrize(
    ("header", "epsg"),
    [
        ("WGS84 UTM 17N", 32617),
        ("wgs84 utm 56s", 32756),
        ("EPSG:32617", 32617),
        ("+proj=utm +zone=17 +datum=WGS84 +units=m +no_defs", None),
        ("EPSG:4326", 4326),
    ],
)
def test_crs_line_forms(header: str, epsg: int | None) -> None:
    """ODM's UTM form, EPSG codes and PROJ strings all name the CRS they say."""
    crs = parse_crs(header)
    if epsg is not None:
        assert crs.to_epsg() == epsg
    else:
        assert crs.utm_zone == "17N"


def test_utm_crs_text_of_toledo_and_sydney() -> None:
    """Toledo (83.6 W) lies in zone 17N; Sydney (151.2 E, 33.9 S) in 56S."""
    assert utm_crs_text(-83.597, 41.6528) == "WGS84 UTM 17N"
    assert utm_crs_text(151.21, -33.87) == "WGS84 UTM 56S"


def test_rows_convert_to_the_region_frame(tmp_path: Path) -> None:
    """A UTM point 30 m east, 40 m north of the anchor reads back at (30, 40) m."""
    e1, n1 = _utm17(30.0, 40.0)
    e2, n2 = _utm17(-12.5, 7.25)
    p = _write(
        tmp_path,
        "WGS84 UTM 17N\n"
        f"{e1:.4f} {n1:.4f} 181.20 1532.4 804.1 DJI_0083.JPG gcp_a\n"
        f"{e1:.4f}\t{n1:.4f}\t181.20\t402.9\t1175.6\tDJI_0084.JPG\tgcp_a\tsurveyed 2024\n"
        f"{e2:.4f} {n2:.4f} 180.90 960 540 video.mp4:1250 chk_1\n",
    )
    g = read_gcp_list(p, REGION)
    assert g.crs_text == "WGS84 UTM 17N"
    assert g.labels == ("gcp_a", "chk_1")
    a, b, c = g.gcps
    assert (a.x_m, a.y_m) == pytest.approx((30.0, 40.0), abs=1e-3)
    assert (c.x_m, c.y_m) == pytest.approx((-12.5, 7.25), abs=1e-3)
    assert (a.z_m, a.u_px, a.v_px, a.image, a.frame, a.line) == (
        181.2, 1532.4, 804.1, "DJI_0083.JPG", None, 2
    )  # fmt: skip
    assert b.extra == ("surveyed", "2024")
    assert (c.image, c.frame, c.is_check) == ("video.mp4", 1250, True)
    assert [x.label for x in g.control] == ["gcp_a", "gcp_a"]
    assert [x.label for x in g.checks] == ["chk_1"]
    assert g.skipped == ()


def test_geographic_crs_reads_lon_then_lat(tmp_path: Path) -> None:
    """In EPSG:4326, geo_x is the longitude: the anchor itself reads back at (0, 0)."""
    p = _write(tmp_path, f"EPSG:4326\n{REGION.anchor_lon} {REGION.anchor_lat} 0 10 10 a.jpg\n")
    (g,) = read_gcp_list(p, REGION).gcps
    assert (g.x_m, g.y_m) == pytest.approx((0.0, 0.0), abs=1e-6)


def test_unnamed_rows_sharing_coordinates_are_one_point(tmp_path: Path) -> None:
    """Rows without a label are grouped by coordinates (as ODM does) and named gcp1, gcp2."""
    p = _write(
        tmp_path,
        "\ufeffEPSG:32617  # UTM 17N\n"
        "# a comment line\n"
        "\n"
        "289370.0 4617630.0 181.0 100 200 a.jpg\n"
        "289400.0 4617630.0 181.0 300 200 a.jpg\n"
        "289370.0 4617630.0 181.0 120 900 b.jpg  # same point as line 4\n",
    )
    g = read_gcp_list(p, REGION)
    assert [x.label for x in g.gcps] == ["gcp1", "gcp2", "gcp1"]
    assert [x.line for x in g.gcps] == [4, 5, 6]


def test_malformed_rows_are_skipped_with_their_line_numbers(tmp_path: Path) -> None:
    """Short rows, non-numbers, NaN, negative pixels and a moved label are each reported."""
    p = _write(
        tmp_path,
        "WGS84 UTM 17N\n"
        "289370.0 4617630.0 181.0 100 200 a.jpg p1\n"
        "289370.0 4617630.0 181.0 100 200\n"
        "289370.0 north 181.0 100 200 a.jpg\n"
        "289370.0 4617630.0 nan 100 200 a.jpg\n"
        "289370.0 4617630.0 181.0 -5 200 a.jpg\n"
        "289375.0 4617630.0 181.0 100 200 b.jpg p1\n",
    )
    g = read_gcp_list(p, REGION)
    assert [x.line for x in g.gcps] == [2]
    reasons = {s.line: s.reason for s in g.skipped}
    assert sorted(reasons) == [3, 4, 5, 6, 7]
    assert "expected 6 columns" in reasons[3] and "got 5" in reasons[3]
    assert "expected a number for geo_y, got 'north'" in reasons[4]
    assert "finite number for geo_z" in reasons[5]
    assert "pixel coordinates >= 0" in reasons[6]
    assert "'p1'" in reasons[7] and "line 2" in reasons[7]
    # 5 m of UTM easting is 4.999 m on the ground here (UTM's scale factor, 2.6 deg off
    # the zone's central meridian).
    assert "4.999 m away" in reasons[7]
    assert str(g.skipped[0]).startswith("line 3: ")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "expected the CRS on line 1.*found an empty file"),
        ("\n289370.0 4617630.0 181.0 100 200 a.jpg\n", "found an empty first line"),
        ("289370.0 4617630.0 181.0 100 200 a.jpg\n", "found a data row '289370.0"),
        ("NAD27 somewhere\n1 2 3 4 5 a.jpg\n", "expected a CRS on line 1.*found 'NAD27 somewhere'"),
        ("WGS84 UTM 61N\n1 2 3 4 5 a.jpg\n", "UTM zone in 1..60"),
        ("EPSG:4978\n1 2 3 4 5 a.jpg\n", "projected or geographic CRS"),
        ("EPSG:32617\n", r"at least one row 'geo_x.*found none \(0 rows skipped\)"),
        ("EPSG:32617\n1 2 3 a.jpg\n", r"found none \(1 rows skipped; line 2: expected 6"),
    ],
)
def test_bad_files_are_one_line_errors(tmp_path: Path, text: str, match: str) -> None:
    """A file without a CRS line or without a valid row raises GcpFileError, one line."""
    with pytest.raises(GcpFileError, match=match) as e:
        read_gcp_list(_write(tmp_path, text), REGION)
    assert "\n" not in str(e.value)


def test_missing_file_and_folder_are_one_line_errors(tmp_path: Path) -> None:
    """A path with nothing at it, or a folder, says what was expected and what was found."""
    with pytest.raises(GcpFileError, match="found nothing there"):
        read_gcp_list(tmp_path / "nope.txt", REGION)
    with pytest.raises(GcpFileError, match="found the folder"):
        read_gcp_list(tmp_path, REGION)


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("video.mp4:0", ("video.mp4", 0)),
        ("flights/f1/video.mp4:1250", ("flights/f1/video.mp4", 1250)),
        ("frames/000123.jpg", ("frames/000123.jpg", 123)),
        ("DJI_0083.JPG", ("DJI_0083.JPG", None)),
        ("photos/0042.jpg", ("photos/0042.jpg", None)),
        ("video.mp4:abc", ("video.mp4:abc", None)),
    ],
)
def test_image_names(name: str, expected: tuple[str, int | None]) -> None:
    """Video frames (NAME:FRAME) and frame files carry a frame index; photos do not."""
    assert parse_image_name(name) == expected


def test_write_then_read_round_trip(tmp_path: Path) -> None:
    """Points written in UTM (or WGS84) read back at the same region coordinates and pixels."""
    pts = (
        Gcp("g1", 12.5, -40.0, 180.5, 100.25, 200.5, "DJI_0083.JPG"),
        Gcp("g1", 12.5, -40.0, 180.5, 900.0, 50.0, "video.mp4", 77),
        Gcp("chk1", -3.0, 8.0, 181.0, 5.0, 6.0, "frames/000012.jpg", 12),
    )
    for crs in ("WGS84 UTM 17N", "EPSG:4326"):
        p = write_gcp_list(tmp_path / f"{crs[:4]}.txt", pts, REGION, crs)
        back = read_gcp_list(p, REGION)
        assert back.crs_text == crs
        for a, b in zip(pts, back.gcps, strict=True):
            assert (b.x_m, b.y_m) == pytest.approx((a.x_m, a.y_m), abs=1e-3)
            assert (b.label, b.z_m, b.u_px, b.v_px, b.image, b.frame) == (
                a.label, a.z_m, a.u_px, a.v_px, a.image, a.frame
            )  # fmt: skip
    assert "video.mp4:77" in p.read_text()


def test_feet_crs_converts_heights_to_metres(tmp_path: Path) -> None:
    """In a CRS in US survey feet (Ohio North, EPSG:3734) z in feet becomes metres."""
    t = Transformer.from_crs(REGION.crs, "EPSG:3734", always_xy=True)
    e, n = t.transform(10.0, 20.0)
    p = _write(tmp_path, f"EPSG:3734\n{e:.3f} {n:.3f} 600.0 1 2 a.jpg\n")
    (g,) = read_gcp_list(p, REGION).gcps
    assert (g.x_m, g.y_m) == pytest.approx((10.0, 20.0), abs=1e-3)
    assert g.z_m == pytest.approx(600.0 * 1200.0 / 3937.0, rel=1e-9)


def test_with_checks_holds_out_named_points() -> None:
    """with_checks turns the named points into check points and refuses unknown labels."""
    g = GcpList(
        "EPSG:32617",
        (
            Gcp("a", 0, 0, 0, 1, 1, "x.jpg"),
            Gcp("b", 5, 0, 0, 1, 1, "x.jpg"),
            Gcp("b", 5, 0, 0, 2, 2, "y.jpg"),
        ),
    )
    h = g.with_checks(["b"])
    assert h.labels == ("a", "chkb") and len(h.checks) == 2 and len(h.control) == 1
    assert np.all([x.is_check for x in h.checks])
    with pytest.raises(GcpFileError, match=r"among \['a', 'b'\], got \['z'\]"):
        g.with_checks(["z"])
