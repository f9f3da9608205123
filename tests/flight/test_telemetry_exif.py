"""Photo EXIF reader: the Toledo set against its index, WebODM headings, DJI XMP, bad photos."""

from __future__ import annotations

import calendar
import csv
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from skyquery.errors import TelemetryError, TelemetryWarning
from skyquery.flight.telemetry import read_exif, read_photos


def exif_time(s: str) -> float:
    """Unix seconds of an EXIF ``YYYY:MM:DD HH:MM:SS`` read as UTC."""
    d, t = s.split(" ")
    y, mo, dd = (int(x) for x in d.split(":"))
    h, mi, se = (int(x) for x in t.split(":"))
    return float(calendar.timegm((y, mo, dd, h, mi, se, 0, 0, 0)))


def test_toledo_matches_exif_index(shared_data: Path) -> None:
    """All 16 Toledo photos: time, lat/lon and altitude agree with exif_index.csv."""
    folder = shared_data / "imagery" / "toledo_photos"
    with (folder / "exif_index.csv").open() as fh:
        index = list(csv.DictReader(fh))
    res = read_photos(folder)
    tel = res.telemetry
    assert res.files == tuple(r["file"] for r in index)
    np.testing.assert_array_equal(tel.t, [exif_time(r["datetime_original"]) for r in index])
    np.testing.assert_allclose(tel.lat, [float(r["gps_lat"]) for r in index], atol=5e-7, rtol=0)
    np.testing.assert_allclose(tel.lon, [float(r["gps_lon"]) for r in index], atol=5e-7, rtol=0)
    alt_col = "gps_altitude_m(relative_to_takeoff?)"
    np.testing.assert_allclose(tel.alt_m, [float(r[alt_col]) for r in index], atol=1e-9)
    assert not tel.has_yaw  # the Inspire 1 wrote no heading and no XMP


def test_toledo_first_photo_by_hand(shared_data: Path) -> None:
    """DJI_0063.JPG: GPSLatitude (41, 32, 54.9491) N, GPSLongitude (83, 41, 56.9966) W, 119.5 m."""
    tel = read_exif(shared_data / "imagery" / "toledo_photos" / "DJI_0063.JPG")
    assert float(tel.lat[0]) == pytest.approx(41 + 32 / 60 + 54.9491 / 3600, abs=1e-12)
    assert float(tel.lon[0]) == pytest.approx(-(83 + 41 / 60 + 56.9966 / 3600), abs=1e-12)
    assert float(tel.alt_m[0]) == 119.5
    assert float(tel.t[0]) == exif_time("2015:10:16 13:23:30")
    assert float(tel.extra["shutter_s"][0]) == 0.0025 and float(tel.extra["fnum"][0]) == 2.8


def test_webodm_gps_track_is_the_heading(shared_data: Path) -> None:
    """The WebODM fixtures' GPSTrack (274.93124368048535 and 283.9550173010381) becomes yaw_deg."""
    res = read_photos(shared_data / "imagery" / "webodm_fixtures")
    tel = res.telemetry
    assert res.files == ("tiny_drone_image.jpg", "tiny_drone_image_2.jpg")
    np.testing.assert_allclose(tel.yaw_deg, [274.93124368048535, 283.9550173010381], rtol=1e-12)
    # GPSLatitude (41, 13, 34.93181999840141) N, GPSLongitude (81, 42, 19.803924003476965) W
    assert float(tel.lat[0]) == pytest.approx(41 + 13 / 60 + 34.93181999840141 / 3600, abs=1e-12)
    assert float(tel.lon[0]) == pytest.approx(
        -(81 + 42 / 60 + 19.803924003476965 / 3600), abs=1e-12
    )
    assert tel.t.tolist() == [exif_time("2015:07:31 14:32:14"), exif_time("2015:07:31 14:32:18")]
    # GPSAltitude 438.18859649122805 is above sea level; with the take-off altitude given:
    tel = read_exif(shared_data / "imagery" / "webodm_fixtures", ground_alt_m=400.0)
    assert float(tel.alt_m[0]) == pytest.approx(38.18859649122805)


def test_dji_xmp_fields(test_data: Path) -> None:
    """DJI XMP: RelativeAltitude is alt_m, FlightYawDegree the yaw, OffsetTimeOriginal the zone.

    telemetry_dji_xmp.jpg was made with Pillow: DateTimeOriginal 2021:05:04 10:20:30,
    SubSecTimeOriginal 25, OffsetTimeOriginal +02:00, GPS (60, 24, 8.13) N (22, 27, 55.76) E,
    GPSAltitude 151.5, and drone-dji RelativeAltitude +120.01, FlightYawDegree -86.80,
    GimbalYawDegree -92.60, FlightPitchDegree -10.90, FlightRollDegree -1.00.
    """
    tel = read_exif(test_data / "telemetry_dji_xmp.jpg")
    assert float(tel.t[0]) == calendar.timegm((2021, 5, 4, 8, 20, 30, 0, 0, 0)) + 0.25
    assert float(tel.lat[0]) == pytest.approx(60 + 24 / 60 + 8.13 / 3600, abs=1e-12)
    assert float(tel.lon[0]) == pytest.approx(22 + 27 / 60 + 55.76 / 3600, abs=1e-12)
    assert float(tel.alt_m[0]) == pytest.approx(120.01)
    assert float(tel.yaw_deg[0]) == pytest.approx(273.2)
    ex = {k: float(v[0]) for k, v in tel.extra.items()}
    assert ex["gimbal_yaw_deg"] == pytest.approx(267.4)
    assert ex["pitch_deg"] == pytest.approx(-10.9) and ex["roll_deg"] == pytest.approx(-1.0)
    assert ex["abs_alt_m"] == 151.5 and ex["gps_alt_m"] == 151.5


def test_photos_without_gps_or_unreadable_are_skipped(test_data: Path, tmp_path: Path) -> None:
    """A JPEG without GPS and a non-image .jpg are skipped with a warning naming them."""
    shutil.copy(test_data / "telemetry_dji_xmp.jpg", tmp_path / "a.jpg")
    Image.new("RGB", (4, 4)).save(tmp_path / "b_no_gps.jpg")
    (tmp_path / "c_not_an_image.JPEG").write_text("not a jpeg")
    (tmp_path / "notes.txt").write_text("ignored: not a photo name")
    with pytest.warns(TelemetryWarning, match=r"skipped 2 of 3 photos .*b_no_gps\.jpg, c_not"):
        res = read_photos(tmp_path)
    assert res.files == ("a.jpg",)


@pytest.mark.parametrize(
    ("setup", "match"),
    [
        ("empty", r"expected a folder of JPEG photos, found none in it"),
        ("no_gps", r"expected photos with an EXIF GPS position and time, found none in 1 file$"),
        ("missing", r"expected a JPEG photo or a folder of them, found nothing"),
    ],
)
def test_no_usable_photo_raises(tmp_path: Path, setup: str, match: str) -> None:
    """An empty folder, a folder without geotags and a missing path raise TelemetryError."""
    folder = tmp_path / "photos"
    if setup != "missing":
        folder.mkdir()
    if setup == "no_gps":
        Image.new("RGB", (4, 4)).save(folder / "x.jpg")
    with pytest.raises(TelemetryError, match=match):
        read_photos(folder)
