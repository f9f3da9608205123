"""read_telemetry: format auto-detection by name and content, and its errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from skyquery.errors import ParamError, TelemetryError
from skyquery.flight.telemetry import detect_format, read_telemetry


@pytest.mark.parametrize(
    ("name", "fmt"),
    [
        ("srt_missing_gps.SRT", "srt"),
        ("telemetry_basic.csv", "csv"),
        ("telemetry_track.gpx", "gpx"),
        ("telemetry_dji_xmp.jpg", "exif"),
        (".", "exif"),
    ],
)
def test_detect_by_name(test_data: Path, name: str, fmt: str) -> None:
    """Extensions (and a folder) decide the format."""
    assert detect_format(test_data / name) == fmt


@pytest.mark.parametrize(
    ("src", "fmt"),
    [
        ("srt_truncated_last_block.SRT", "srt"),
        ("telemetry_basic.csv", "csv"),
        ("telemetry_track.gpx", "gpx"),
        ("telemetry_dji_xmp.jpg", "exif"),
    ],
)
def test_detect_by_content_without_extension(
    test_data: Path, tmp_path: Path, src: str, fmt: str
) -> None:
    """Without a telling extension the first bytes decide."""
    dst = tmp_path / "upload.dat"
    shutil.copy(test_data / src, dst)
    assert detect_format(dst) == fmt


def test_auto_reads_each_format(test_data: Path) -> None:
    """read_telemetry gives the same rows as the format's own reader (first sample checked)."""
    assert float(read_telemetry(test_data / "telemetry_basic.csv").t[0]) == 1600000000.5
    assert float(read_telemetry(test_data / "telemetry_track.gpx").lat[1]) == 41.5001
    assert float(read_telemetry(test_data / "telemetry_dji_xmp.jpg").alt_m[0]) == 120.01
    assert float(read_telemetry(test_data / "srt_bom_crlf_font.SRT", "srt").lon[0]) == 2.234156


def test_auto_reads_the_dji_flight_log(shared_data: Path) -> None:
    """A CSV with Time(seconds),Latitude,Longitude goes to the DJI flight-log reader."""
    tel = read_telemetry(shared_data / "telemetry" / "dji_geotag_log.csv")
    assert len(tel) == 92 and float(tel.lat[0]) == -44.69009395


@pytest.mark.parametrize(
    ("name", "fmt", "err", "match"),
    [
        (
            "telemetry_unknown.txt",
            "auto",
            TelemetryError,
            r"telemetry_unknown\.txt: expected a DJI SRT, a telemetry CSV, a GPX or JPEG photos, "
            r"found a '\.txt' file starting with 'hello world'",
        ),
        (
            "no_such_file.srt",
            "auto",
            TelemetryError,
            r"no_such_file\.srt: expected a telemetry file or photo folder, got a missing path",
        ),
        (
            "telemetry_basic.csv",
            "kml",
            ParamError,
            r"telemetry format must be one of auto, srt, csv, gpx, exif, got 'kml'",
        ),
        (".", "csv", TelemetryError, r"expected a CSV file, found a folder"),
    ],
)
def test_errors(test_data: Path, name: str, fmt: str, err: type[Exception], match: str) -> None:
    """Unknown content, missing paths and bad format names raise with the path and the finding."""
    with pytest.raises(err, match=match):
        read_telemetry(test_data / name, format=fmt)


def test_dji_binary_flight_record_is_named_not_dumped(tmp_path: Path) -> None:
    """A DJI binary flight record is refused in words, with what to convert it to, no raw bytes."""
    rec = tmp_path / "DJIFlightRecord_2015-12-29_[19-05-48].txt"
    rec.write_bytes(b"\x9c\x01\x00\x00\x00\x00\x00\xbe\x01\x04\x00\x012J\xa7A\tO" * 20)
    with pytest.raises(TelemetryError) as e:
        read_telemetry(rec)
    assert str(e.value) == (
        f"{rec}: expected a DJI SRT, a telemetry CSV, a GPX or JPEG photos, found a DJI binary "
        "flight record, which SkyQuery cannot read: convert it with a flight-log tool (DatCon "
        "for .DAT, djiparsetxt or an online log viewer for .txt) to a CSV with the columns "
        "t,lon,lat,alt_m,yaw_deg"
    )
    other = tmp_path / "blob"
    other.write_bytes(bytes(range(256)))
    with pytest.raises(TelemetryError, match=r"found a file without an extension of binary data$"):
        read_telemetry(other)
