"""``skyquery telemetry``: normalised CSV on stdout, warnings and errors on stderr."""

from __future__ import annotations

from pathlib import Path

from skyquery.flight.telemetry import read_csv


def test_prints_normalised_csv_for_an_srt(cli, shared_data: Path) -> None:  # type: ignore[no-untyped-def]
    """p4_rtk.SRT prints the core header first and its first block's values."""
    srt = shared_data / "telemetry" / "dji_srt" / "p4_rtk.SRT"
    code, out, err = cli("telemetry", srt)
    assert code == 0
    # The file has no dates, so its clock is relative, and stderr says so in one line.
    assert err.splitlines() == [
        f"warning: {srt}: expected a date in the file, its name or the creation time of its "
        "video, got none, so t is seconds since the recording started, not Unix time "
        "(give --start with ISO 8601 or Unix seconds)"
    ]
    lines = out.splitlines()
    assert len(lines) == 56  # header + 55 blocks
    assert lines[0].startswith("t,lon,lat,alt_m,yaw_deg,")
    # GPS (-58.851745, -34.237922, 15), H 85.80m, F.PRY (2.7°, -7.0°, 110.1°)
    assert lines[1].startswith("0.000000,-58.85174500,-34.23792200,85.8,110.1,")


def test_empty_yaw_and_round_trip(cli, test_data: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Unknown yaw is an empty cell, and the output reads back as the same telemetry."""
    code, out, _ = cli("telemetry", test_data / "telemetry_track.gpx", "--format", "gpx")
    assert code == 0
    assert out.splitlines() == [
        "t,lon,lat,alt_m,yaw_deg,abs_alt_m",
        "1445001810.000000,-83.70000000,41.50000000,0,,182",
        "1445001811.500000,-83.70000000,41.50010000,20.5,,202.5",
        "1445001820.000000,-83.70010000,41.50020000,120,,302",
    ]
    (tmp_path / "out.csv").write_text(out)
    assert read_csv(tmp_path / "out.csv").alt_m.tolist() == [0.0, 20.5, 120.0]


def test_skipped_blocks_warn_on_stderr(cli, test_data: Path) -> None:  # type: ignore[no-untyped-def]
    """A truncated block is reported as one warning line; stdout keeps the good rows."""
    code, out, err = cli("telemetry", test_data / "srt_truncated_last_block.SRT")
    assert code == 0
    assert len(out.splitlines()) == 3
    assert err.startswith("warning: ") and "srt_truncated_last_block.SRT: skipped 1 of 3" in err


def test_bad_file_exits_2_with_the_file_named(cli, test_data: Path) -> None:  # type: ignore[no-untyped-def]
    """An unreadable input prints 'error: <file>: ...' and exits 2, with nothing on stdout."""
    bad = test_data / "telemetry_unknown.txt"
    code, out, err = cli("telemetry", bad)
    assert code == 2 and out == ""
    assert err.startswith(f"error: {bad}: expected a DJI SRT")
    code, _, err = cli("telemetry", test_data / "missing.SRT")
    assert code == 2 and err.startswith(f"error: {test_data / 'missing.SRT'}: ")


def test_bad_format_option_exits_2(cli, test_data: Path) -> None:  # type: ignore[no-untyped-def]
    """An unknown --format is a usage error (exit 2)."""
    code, _, err = cli("telemetry", test_data / "telemetry_basic.csv", "--format", "kml")
    assert code == 2 and err.startswith("error: ") and "kml" in err


def test_help_has_an_example(cli) -> None:  # type: ignore[no-untyped-def]
    """--help shows an Example: block with a runnable command line."""
    code, out, _ = cli("telemetry", "--help")
    assert code == 0
    assert "Example:" in out and "skyquery telemetry DJI_0001.SRT > telemetry.csv" in out


def test_start_puts_a_dateless_srt_on_unix_time(cli, test_data: Path) -> None:  # type: ignore[no-untyped-def]
    """--start 2023-05-21T14:30:15Z makes the cue times Unix seconds, with no warning."""
    code, out, err = cli(
        "telemetry", test_data / "srt_no_date.SRT", "--start", "2023-05-21T14:30:15Z"
    )
    assert (code, err) == (0, "")
    # 2023-05-21 14:30:15 UTC = 1672531200 (2023-01-01) + 140 days + 52215 s.
    assert [ln.split(",")[0] for ln in out.splitlines()[1:]] == [
        "1684679415.000000",
        "1684679416.000000",
        "1684679417.000000",
    ]


def test_dated_file_name_needs_no_start(cli, test_data: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """DJI_20230521143015_0001.SRT takes its start from its name, with no warning."""
    srt = tmp_path / "DJI_20230521143015_0001.SRT"
    srt.write_bytes((test_data / "srt_no_date.SRT").read_bytes())
    code, out, err = cli("telemetry", srt)
    assert (code, err) == (0, "")
    assert out.splitlines()[1].startswith("1684679415.000000,8.20900000,47.46920000,")


def test_relative_clock_warns_once(cli, test_data: Path) -> None:  # type: ignore[no-untyped-def]
    """The dateless geotag log prints t from 0.3 s and one warning line on stderr."""
    log = test_data / "telemetry_dji_geotag_log.csv"
    code, out, err = cli("telemetry", log)
    assert code == 0
    assert out.splitlines()[1].startswith("0.300000,")
    [line] = err.splitlines()
    assert line.startswith(f"warning: {log}: expected a date in the file") and "--start" in line


def test_bad_start_is_one_error_line(cli, test_data: Path) -> None:  # type: ignore[no-untyped-def]
    """A --start that is no time, or --start on a dated file, exits 2 with one error line."""
    code, out, err = cli("telemetry", test_data / "srt_no_date.SRT", "--start", "noon")
    assert (code, out) == (2, "")
    assert err.splitlines() == [
        "error: expected --start as ISO 8601 (2023-05-21T14:30:15Z) or Unix seconds, got 'noon'"
    ]
    code, _, err = cli("telemetry", test_data / "telemetry_basic.csv", "--start", "1684679415")
    assert code == 2 and err.startswith("error: expected --start only for telemetry without dates")


def test_binary_flight_record_is_one_readable_line(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A DJI binary flight record exits 2 with one printable line that says what to do."""
    rec = tmp_path / "DJIFlightRecord_2015-12-29_[19-05-48].txt"
    rec.write_bytes(b"\x9c\x01\x00\x00\x00\xbe\x01\x04\x00\x012J\xa7A\tO" * 30)
    code, out, err = cli("telemetry", rec)
    assert (code, out) == (2, "")
    [line] = err.splitlines()
    assert "DJI binary flight record" in line and "CSV" in line
    assert line.isprintable() and "\\x" not in line
