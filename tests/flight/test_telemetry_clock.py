"""Putting a dateless telemetry clock on Unix time: --start, the video's creation time, the name."""

from __future__ import annotations

import shutil
from pathlib import Path

import av
import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.flight.model import Telemetry
from skyquery.flight.telemetry import (
    date_from_name,
    parse_start,
    read_csv,
    read_telemetry,
    resolve_clock,
)

#: 2023-05-21 14:30:15 UTC: 2023-01-01 is 1672531200, plus 140 days, plus 52215 s.
T_2023_05_21_143015 = 1684679415.0
#: 2022-01-02 03:04:05 UTC: 2022-01-01 is 1640995200, plus 1 day, plus 11045 s.
T_2022_01_02_030405 = 1641092645.0


def _video(path: Path, creation_time: str | None) -> Path:
    """A one-frame H.264 video, with ``creation_time`` in its container metadata when given."""
    with av.open(str(path), "w") as c:
        if creation_time is not None:
            c.metadata["creation_time"] = creation_time
        s = c.add_stream("libx264", rate=10)
        s.width, s.height, s.pix_fmt = 64, 48, "yuv420p"
        frame = av.VideoFrame.from_ndarray(np.zeros((48, 64, 3), np.uint8), format="rgb24")
        for pkt in [*s.encode(frame), *s.encode()]:
            c.mux(pkt)
    return path


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("2023-05-21T14:30:15Z", T_2023_05_21_143015),
        ("2023-05-21T14:30:15", T_2023_05_21_143015),  # no zone: UTC
        ("2023-05-21T16:30:15+02:00", T_2023_05_21_143015),
        ("1684679415", T_2023_05_21_143015),
        ("1684679415.25", T_2023_05_21_143015 + 0.25),
    ],
)
def test_parse_start_iso_or_unix(text: str, expected: float) -> None:
    """--start takes ISO 8601 (no zone is UTC) or Unix seconds."""
    assert parse_start(text) == expected


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("yesterday", r"expected --start as ISO 8601 .* or Unix seconds, got 'yesterday'"),
        ("0", r"expected --start between 2000-01-01 and 2100-01-01 .*, got '0'"),
        ("-5", r"between 2000-01-01 and 2100-01-01"),
        ("1e20", r"between 2000-01-01 and 2100-01-01"),
        ("nan", r"between 2000-01-01 and 2100-01-01"),
    ],
)
def test_parse_start_refuses(text: str, match: str) -> None:
    """Unparsable, zero, negative, huge and NaN starts are ParamErrors naming --start."""
    with pytest.raises(ParamError, match=match):
        parse_start(text)


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("DJI_20230521143015_0001.SRT", T_2023_05_21_143015),
        ("DJI_20230521143015_0001_D.MP4", T_2023_05_21_143015),
        ("2023-05-21_14-30-15.srt", T_2023_05_21_143015),
        ("flight 2023-05-21T14:30:15.csv", T_2023_05_21_143015),
        # 2015-01-01 is 1420070400, Dec 29 is 362 days later, 19:05:48 is 68748 s.
        ("DJIFlightRecord_2015-12-29_[19-05-48].csv", 1451415948.0),
        ("DJI_0001.SRT", None),
        ("DJI_20231341143015_0001.SRT", None),  # month 13
        ("X_120230521143015.SRT", None),  # 15 digits: not a date
    ],
)
def test_date_from_name(name: str, expected: float | None) -> None:
    """DJI's dated names give their time (as UTC); names without a valid date give None."""
    assert date_from_name(name) == expected


def test_srt_without_dates_is_relative(test_data: Path) -> None:
    """An SRT with only cue lines reads as t = cue seconds on a relative clock."""
    tel = read_telemetry(test_data / "srt_no_date.SRT")
    assert tel.clock == "relative"
    assert tel.t.tolist() == [0.0, 1.0, 2.0]


def test_dji_geotag_log_is_relative(test_data: Path) -> None:
    """The DJI geotag flight-log CSV counts seconds since the log started: a relative clock."""
    tel = read_telemetry(test_data / "telemetry_dji_geotag_log.csv")
    assert tel.clock == "relative"
    assert tel.t.tolist() == [0.3, 0.4, 0.5]
    anchored = resolve_clock(tel, test_data / "telemetry_dji_geotag_log.csv", start_t="1684679415")
    assert anchored.clock == "absolute"
    assert anchored.t == pytest.approx(T_2023_05_21_143015 + np.array([0.3, 0.4, 0.5]), abs=1e-6)


def test_dated_srt_and_csv_are_absolute(test_data: Path) -> None:
    """A file with its own dates keeps them: clock 'absolute', and --start is refused."""
    tel = read_csv(test_data / "telemetry_basic.csv")
    assert tel.clock == "absolute"
    assert resolve_clock(tel, test_data / "telemetry_basic.csv") is tel
    with pytest.raises(ParamError, match=r"expected --start only for telemetry without dates"):
        resolve_clock(tel, test_data / "telemetry_basic.csv", start_t=T_2023_05_21_143015)


def test_start_from_the_file_name(test_data: Path, tmp_path: Path) -> None:
    """DJI_20230521143015_0001.SRT without dates inside starts at 2023-05-21 14:30:15."""
    srt = tmp_path / "DJI_20230521143015_0001.SRT"
    shutil.copy(test_data / "srt_no_date.SRT", srt)
    tel = resolve_clock(read_telemetry(srt), srt)
    assert tel.clock == "absolute"
    assert tel.t.tolist() == [T_2023_05_21_143015 + k for k in (0.0, 1.0, 2.0)]


def test_start_from_the_sibling_video_beats_the_name(test_data: Path, tmp_path: Path) -> None:
    """The sibling video's creation time comes before the date in the name."""
    srt = tmp_path / "DJI_20230521143015_0001.SRT"
    shutil.copy(test_data / "srt_no_date.SRT", srt)
    _video(tmp_path / "DJI_20230521143015_0001.MP4", "2022-01-02T03:04:05.000000Z")
    tel = resolve_clock(read_telemetry(srt), srt)
    assert tel.t.tolist() == [T_2022_01_02_030405 + k for k in (0.0, 1.0, 2.0)]


def test_start_option_beats_every_other_source(test_data: Path, tmp_path: Path) -> None:
    """start_t overrides both the video's creation time and the name."""
    srt = tmp_path / "DJI_20230521143015_0001.SRT"
    shutil.copy(test_data / "srt_no_date.SRT", srt)
    _video(tmp_path / "DJI_20230521143015_0001.MP4", "2022-01-02T03:04:05Z")
    tel = resolve_clock(read_telemetry(srt), srt, start_t="2000-01-01T00:00:00Z")
    assert tel.t.tolist() == [946684800.0, 946684801.0, 946684802.0]


def test_no_source_stays_relative(test_data: Path, tmp_path: Path) -> None:
    """No start anywhere (a video without creation time, an undated name): still relative."""
    srt = tmp_path / "DJI_0001.SRT"
    shutil.copy(test_data / "srt_no_date.SRT", srt)
    _video(tmp_path / "DJI_0001.MP4", None)
    tel = resolve_clock(read_telemetry(srt), srt)
    assert tel.clock == "relative"
    assert tel.t.tolist() == [0.0, 1.0, 2.0]


def test_anchor_needs_a_relative_clock() -> None:
    """anchored() moves a relative clock once; an absolute one is a ParamError."""
    tel = Telemetry.from_columns(
        t=[0.0, 2.0], lon=[8.0, 8.0], lat=[50.0, 50.0], alt_m=[1.0, 1.0], clock="relative"
    )
    moved = tel.anchored(1700000000.0)
    assert (moved.t.tolist(), moved.clock, moved[1:].clock) == (
        [1700000000.0, 1700000002.0],
        "absolute",
        "absolute",
    )
    with pytest.raises(ParamError, match="already in Unix seconds"):
        moved.anchored(1.0)
    with pytest.raises(ParamError, match=r"telemetry clock must be one of absolute, relative"):
        Telemetry.from_columns(t=[0.0], lon=[8.0], lat=[50.0], alt_m=[1.0], clock="local")
