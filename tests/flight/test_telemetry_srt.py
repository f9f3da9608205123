"""DJI SRT reader: every layout family on its real file, the broken files, edge cases."""

from __future__ import annotations

import calendar
import functools
import math
from pathlib import Path

import numpy as np
import pytest

from skyquery.errors import ParamError, TelemetryError, TelemetryWarning
from skyquery.flight.telemetry import SrtTelemetry, parse_srt, read_srt


def utc(y: int, mo: int, d: int, h: int, mi: int, s: int, frac: float = 0.0) -> float:
    """Unix seconds of a UTC wall-clock time (the SRT clock read as UTC)."""
    return calendar.timegm((y, mo, d, h, mi, s, 0, 0, 0)) + frac


@functools.cache
def parsed(path: Path) -> SrtTelemetry:
    """parse_srt, once per file for this module (the 50 Hz files take a moment)."""
    return parse_srt(path)


@pytest.fixture(scope="module")
def srt_dir(shared_data: Path) -> Path:
    """The folder of real DJI SRT samples."""
    return shared_data / "telemetry" / "dji_srt"


# file, samples, time_absolute, layouts, first (t, lat, lon, alt_m, yaw_deg), with the raw lines.
FAMILIES = [
    # HOME(149.0251,-20.2532) 2017.08.05 14:11:51 / GPS(149.0251,-20.2533,16) BAROMETER:1.9
    (
        "mavic_pro.SRT",
        468,
        True,
        ("gps_barometer",),
        (utc(2017, 8, 5, 14, 11, 51), -20.2533, 149.0251, 1.9, math.nan),
    ),
    # HOME(149.0251,-20.2532) 2017.8.5 14:11:51 / GPS(149.0251,-20.2533,16) Hb:1.9 Hs:1.9
    (
        "old_format.SRT",
        468,
        True,
        ("gps_barometer",),
        (utc(2017, 8, 5, 14, 11, 51), -20.2533, 149.0251, 1.9, math.nan),
    ),
    # 00:00:00,000 --> ... / GPS (-121.7458, 48.0771, 17), D 221.21m, H 200.70m, H.S n/a
    ("mavic_mini.SRT", 117, False, ("gps_dh",), (0.0, 48.0771, -121.7458, 200.70, math.nan)),
    # GPS (8.2090, 47.4692, 18), D 49.21m, H 45.60m, H.S 0.00m/s, V.S 0.00m/s
    ("p4p_sample.SRT", 5, False, ("gps_dh",), (0.0, 47.4692, 8.2090, 45.60, math.nan)),
    # GPS (-82.6669, 27.7716, 10), D 2.80m, H 0.00m
    ("webodm_fixture_video.srt", 3, False, ("gps_dh",), (0.0, 27.7716, -82.6669, 0.0, math.nan)),
    # GPS (-58.851745, -34.237922, 15), ... H 85.80m, ... F.PRY (2.7°, -7.0°, 110.1°)
    ("p4_rtk.SRT", 55, False, ("gps_pry",), (0.0, -34.237922, -58.851745, 85.80, 110.1)),
    # 00:15:04,904 --> / GPS (-59.409424, -34.650200, 16), H 17.39m, F.PRY (-8.9°, 2.9°, -75.0°);
    # block 7: 00:15:09,942 --> with 2020-10-07 12:00:10,123,182, so block 1 is 5.038 s earlier.
    (
        "mix_p4rtk_mavic2pro.srt",
        12,
        True,
        ("gps_pry", "bracketed"),
        (utc(2020, 10, 7, 12, 0, 10, 0.123182) - 5.038, -34.650200, -59.409424, 17.39, 285.0),
    ),
    # 2019-09-27 10:28:08,438,904 / [latitude : -35.080155] [longtitude : -60.286702] (no altitude)
    (
        "mavic_2pro_new.SRT",
        8952,
        True,
        ("bracketed",),
        (utc(2019, 9, 27, 10, 28, 8, 0.438904), -35.080155, -60.286702, math.nan, math.nan),
    ),
    # 2020-04-02 15:19:58,720,764 / [latitude : 31.452012] [longtitude : 74.398751]
    # [altitude: 213.983002] (absolute: alt_m is 0 at the first block)
    (
        "m2zoom.SRT",
        7113,
        True,
        ("bracketed",),
        (utc(2020, 4, 2, 15, 19, 58, 0.720764), 31.452012, 74.398751, 0.0, math.nan),
    ),
    # 2022-08-07 13:40:40,774,808 / [latitude: 41.424724] [longitude: 2.234156] [altitude: 117.0]
    (
        "air2s.srt",
        17,
        True,
        ("bracketed",),
        (utc(2022, 8, 7, 13, 40, 40, 0.774808), 41.424724, 2.234156, 0.0, math.nan),
    ),
    # 2022-05-01 15:01:58,531,716 / [latitude: 41.420684] [longitude: 2.162162] [altitude: 27.3]
    (
        "mavic_air2.srt",
        25,
        True,
        ("bracketed",),
        (utc(2022, 5, 1, 15, 1, 58, 0.531716), 41.420684, 2.162162, 0.0, math.nan),
    ),
    # 2021-12-25 12:27:52.373 / [latitude: 3.41531] [longitude: -3.37440]
    # [rel_alt: -2.400 abs_alt: 0.401]
    (
        "MAVIC3.srt",
        12318,
        True,
        ("bracketed_rel_abs",),
        (utc(2021, 12, 25, 12, 27, 52, 0.373), 3.41531, -3.37440, -2.400, math.nan),
    ),
    # 2022.06.21 16:06:17 / GPS(36.6146,-6.1120,0.0M) BAROMETER:0.3M (latitude first)
    (
        "matrice_300.srt",
        381,
        True,
        ("matrice300",),
        (utc(2022, 6, 21, 16, 6, 17), 36.6146, -6.1120, 0.3, math.nan),
    ),
]


@pytest.mark.parametrize(
    ("name", "n", "absolute", "layouts", "first"), FAMILIES, ids=[f[0] for f in FAMILIES]
)
def test_family_first_sample_and_count(
    srt_dir: Path,
    name: str,
    n: int,
    absolute: bool,
    layouts: tuple[str, ...],
    first: tuple[float, float, float, float, float],
) -> None:
    """Each layout family's first sample and sample count match the values read by hand."""
    res = parsed(srt_dir / name)
    tel = res.telemetry
    assert len(tel) == n
    assert res.time_absolute is absolute
    assert res.layouts == layouts
    assert res.skipped_blocks == () and res.repeated_time_blocks == ()
    got = (tel.t[0], tel.lat[0], tel.lon[0], tel.alt_m[0], tel.yaw_deg[0])
    np.testing.assert_allclose(got, first, rtol=0, atol=1e-6, equal_nan=True)
    assert tel.source == str(srt_dir / name)


def test_p4_rtk_attitude_and_speeds(srt_dir: Path) -> None:
    """P4 RTK block 2 gives aircraft and gimbal attitude, speeds and home as extras."""
    # GPS (-58.851740, -34.237911, 15), HOME (-58.847509, -34.232707, -57.98m), D 697.41m,
    # H 85.83m, H.S 2.88m/s, V.S 0.00m/s, F.PRY (3.0°, -19.9°, 110.3°), G.PRY (-24.4°, 0.0°, 110.5°)
    tel = read_srt(srt_dir / "p4_rtk.SRT")
    ex = {k: float(v[1]) for k, v in tel.extra.items()}
    assert float(tel.t[1]) == 1.0 and float(tel.yaw_deg[1]) == pytest.approx(110.3)
    assert ex["pitch_deg"] == pytest.approx(3.0) and ex["roll_deg"] == pytest.approx(-19.9)
    assert ex["gimbal_pitch_deg"] == pytest.approx(-24.4)
    assert ex["gimbal_yaw_deg"] == pytest.approx(110.5)
    assert ex["speed_mps"] == pytest.approx(2.88) and ex["vspeed_mps"] == 0.0
    assert ex["dist_home_m"] == pytest.approx(697.41)
    assert ex["home_alt_m"] == pytest.approx(-57.98) and ex["satellites"] == 15
    assert ex["fnum"] == pytest.approx(5.6) and ex["shutter_s"] == pytest.approx(1 / 400)


def test_mavic3_last_sample_and_extras(srt_dir: Path) -> None:
    """The 50 Hz Mavic 3 file's last block keeps rel_alt as alt_m and abs_alt as an extra."""
    # 00:04:06,340 --> 00:04:06,360 / FrameCnt: 12318 / 2021-12-25 12:31:58.710 /
    # [iso: 170] [shutter: 1/8000.0] [fnum: 3.5] ... [latitude: 3.41368] [longitude: -3.37721]
    # [rel_alt: 3.600 abs_alt: 6.401]
    tel = parsed(srt_dir / "MAVIC3.srt").telemetry
    assert float(tel.t[-1]) == pytest.approx(utc(2021, 12, 25, 12, 31, 58, 0.710), abs=1e-6)
    assert (float(tel.lat[-1]), float(tel.lon[-1])) == (3.41368, -3.37721)
    assert float(tel.alt_m[-1]) == pytest.approx(3.6)
    assert float(tel.extra["abs_alt_m"][-1]) == pytest.approx(6.401)
    assert float(tel.extra["video_t_s"][-1]) == pytest.approx(246.340)
    assert float(tel.extra["frame_cnt"][-1]) == 12318
    assert float(tel.extra["shutter_s"][-1]) == pytest.approx(1 / 8000)
    assert float(tel.extra["fnum"][-1]) == pytest.approx(3.5)


def test_m2zoom_absolute_altitude_relative_to_first_or_given_ground(srt_dir: Path) -> None:
    """An absolute [altitude:] becomes height above the first sample, or above ground_alt_m."""
    # first [altitude: 213.983002], last [altitude: 264.541992]
    tel = parsed(srt_dir / "m2zoom.SRT").telemetry
    assert float(tel.alt_m[-1]) == pytest.approx(264.541992 - 213.983002)
    assert float(tel.extra["abs_alt_m"][-1]) == pytest.approx(264.541992)
    # air2s.srt block 1: [altitude: 117.000000]
    tel = read_srt(srt_dir / "air2s.srt", ground_alt_m=110.0)
    assert float(tel.alt_m[0]) == pytest.approx(7.0)


def test_old_whole_second_clock_follows_cue_steps(srt_dir: Path) -> None:
    """Whole-second date-times are anchored once, then times step with the cues (1 s)."""
    tel = read_srt(srt_dir / "mavic_pro.SRT")
    np.testing.assert_allclose(np.diff(tel.t), 1.0)
    # block 468: 00:07:48,000 --> / 2017.08.05 14:19:39 / GPS(149.0251,-20.2532,16) BAROMETER:0.0
    # The cue is 467 s after block 1's (00:00:01,000); the camera clock gained a second.
    assert float(tel.t[-1]) == utc(2017, 8, 5, 14, 11, 51) + 467.0
    assert float(tel.alt_m[-1]) == 0.0


def test_utc_offset_moves_the_clock(srt_dir: Path) -> None:
    """utc_offset_s (local minus UTC) is subtracted from the camera's date-time."""
    tel = read_srt(srt_dir / "air2s.srt", utc_offset_s=7200.0)
    assert float(tel.t[0]) == pytest.approx(utc(2022, 8, 7, 11, 40, 40, 0.774808), abs=1e-6)


def test_mavic_pro_buggy_skips_no_fix_blocks(srt_dir: Path) -> None:
    """GPS(N/A,N/A,n) blocks 15-30 are skipped with a warning naming the file."""
    with pytest.warns(TelemetryWarning, match=r"mavic_pro_buggy\.SRT: skipped 16 of 546"):
        res = parse_srt(srt_dir / "mavic_pro_buggy.SRT")
    assert res.skipped_blocks == tuple(range(15, 31))
    assert len(res.telemetry) == 530
    # block 1: 2018.08.19 08:00:36 / GPS(-1.2218,42.4668,11) BAROMETER:0.0
    assert float(res.telemetry.t[0]) == utc(2018, 8, 19, 8, 0, 36)
    assert (float(res.telemetry.lat[0]), float(res.telemetry.lon[0])) == (42.4668, -1.2218)


def test_mavic_2_style_repeated_times_are_skipped(srt_dir: Path) -> None:
    """Cue-less Mavic 2 blocks whose date-time repeats are skipped, with a warning."""
    with pytest.warns(TelemetryWarning, match=r"5 blocks whose time does not advance"):
        res = parse_srt(srt_dir / "mavic_2_style.SRT")
    assert res.repeated_time_blocks == (281, 285, 289, 293, 297)
    tel = res.telemetry
    assert len(tel) == 463
    # 2017.08.05 14:11:51,393,525,393,525 / [latitude : -20.2533] [longtitude : 149.0251]
    assert float(tel.t[0]) == pytest.approx(utc(2017, 8, 5, 14, 11, 51, 0.393525), abs=1e-6)
    assert (float(tel.lat[0]), float(tel.lon[0])) == (-20.2533, 149.0251)
    assert bool(np.all(np.isnan(tel.alt_m))) and bool(np.all(np.isnan(tel.extra["video_t_s"])))


def test_broken_incomplete_truncated_last_block(srt_dir: Path) -> None:
    """broken_incomplete.SRT: block 20 stops after its HOME line and is skipped."""
    with pytest.warns(TelemetryWarning, match=r"broken_incomplete\.SRT: .*\(blocks 20\)"):
        tel = read_srt(srt_dir / "broken_incomplete.SRT")
    assert len(tel) == 19
    # HOME(-58.4563,-34.7386) 2017.07.03 10:15:03 / GPS(-58.4563,-34.7383,19) BAROMETER:20.1
    assert float(tel.t[0]) == utc(2017, 7, 3, 10, 15, 3)
    assert (float(tel.lat[0]), float(tel.lon[0]), float(tel.alt_m[0])) == (-34.7383, -58.4563, 20.1)


def test_broken_incomplete2_cut_lines(srt_dir: Path) -> None:
    """broken_incomplete2.SRT: blocks 3 ("[latit") and 6 ("[lo") are skipped."""
    with pytest.warns(TelemetryWarning, match=r"broken_incomplete2\.SRT: skipped 2 of 6 .*3, 6"):
        res = parse_srt(srt_dir / "broken_incomplete2.SRT")
    assert res.skipped_blocks == (3, 6)
    tel = res.telemetry
    assert len(tel) == 4
    # block 5: [latitude : -34.869945] [longtitude : -57.823383]
    assert (float(tel.lat[-1]), float(tel.lon[-1])) == (-34.869945, -57.823383)
    assert float(tel.t[0]) == pytest.approx(utc(2020, 8, 12, 8, 55, 21, 0.745078), abs=1e-6)


@pytest.mark.parametrize(
    ("name", "match"),
    [
        (
            "broken_empty.SRT",
            r"broken_empty\.SRT: expected DJI SRT subtitle blocks, found an empty",
        ),
        ("broken_empty2.SRT", r"broken_empty2\.SRT: .*found none in 1 block$"),
        ("mavic_air.SRT", r"mavic_air\.SRT: .*GPS position .*found none in 2 blocks"),
    ],
)
def test_files_without_a_usable_block_raise(srt_dir: Path, name: str, match: str) -> None:
    """Empty files and files with no GPS at all raise TelemetryError naming the file."""
    with pytest.raises(TelemetryError, match=match):
        read_srt(srt_dir / name)


def test_tiny_truncated_last_block(test_data: Path) -> None:
    """A block cut inside its GPS field is skipped; the two good blocks are read."""
    with pytest.warns(TelemetryWarning, match=r"srt_truncated_last_block\.SRT: .*\(blocks 3\)"):
        tel = read_srt(test_data / "srt_truncated_last_block.SRT")
    assert tel.t.tolist() == [0.0, 1.0]
    assert tel.lon.tolist() == [8.2090, 8.2092] and tel.alt_m.tolist() == [45.6, 46.6]


def test_tiny_missing_gps_and_no_fix(test_data: Path) -> None:
    """A block without GPS and a GPS(0.0,0.0,0) no-fix block are both skipped."""
    with pytest.warns(TelemetryWarning, match=r"skipped 2 of 4 .*\(blocks 2, 3\)"):
        tel = read_srt(test_data / "srt_missing_gps.SRT")
    assert tel.t.tolist() == [utc(2017, 8, 5, 14, 11, 51), utc(2017, 8, 5, 14, 11, 54)]
    assert tel.alt_m.tolist() == [1.9, 2.2]


def test_tiny_bom_crlf_font_tags(test_data: Path) -> None:
    """A UTF-8 BOM, CRLF line ends, <font> tags and extra blank lines do not disturb parsing."""
    res = parse_srt(test_data / "srt_bom_crlf_font.SRT")
    tel = res.telemetry
    assert len(tel) == 2 and res.skipped_blocks == ()
    assert float(tel.t[1]) == pytest.approx(utc(2022, 8, 7, 13, 40, 40, 0.808164), abs=1e-6)
    assert (float(tel.lat[1]), float(tel.lon[1])) == (41.424725, 2.234147)
    assert tel.alt_m.tolist() == [0.0, 1.5]
    assert tel.extra["frame_cnt"].tolist() == [1.0, 2.0]


def test_pry_yaw_wraps_to_0_360(test_data: Path) -> None:
    """DJI yaw in -180..180 becomes degrees clockwise from north in [0, 360)."""
    tel = read_srt(test_data / "srt_pry_yaw_wrap.SRT")
    np.testing.assert_allclose(tel.yaw_deg, [179.9, 180.1, 359.5])
    np.testing.assert_allclose(tel.extra["gimbal_yaw_deg"], [179.0, 181.0, 359.0])


def test_bad_parameters_raise() -> None:
    """A non-finite utc_offset_s is a ParamError before any file is read."""
    with pytest.raises(ParamError, match="utc_offset_s must be a finite number, got nan"):
        read_srt("never-read.SRT", utc_offset_s=math.nan)


def test_missing_file_names_the_path(tmp_path: Path) -> None:
    """A path that does not exist raises TelemetryError naming it."""
    with pytest.raises(
        TelemetryError, match=r"nope\.SRT: expected a telemetry file, got a missing path"
    ):
        read_srt(tmp_path / "nope.SRT")
