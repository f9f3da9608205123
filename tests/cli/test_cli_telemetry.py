"""``skyquery telemetry``: normalised CSV on stdout, warnings and errors on stderr."""

from __future__ import annotations

from pathlib import Path

from skyquery.flight.telemetry import read_csv


def test_prints_normalised_csv_for_an_srt(cli, shared_data: Path) -> None:  # type: ignore[no-untyped-def]
    """p4_rtk.SRT prints the core header first and its first block's values."""
    code, out, err = cli("telemetry", shared_data / "telemetry" / "dji_srt" / "p4_rtk.SRT")
    assert code == 0 and err == ""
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
