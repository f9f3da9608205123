"""``skyquery ingest`` and ``skyquery export`` on the command line."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from media_helpers import write_test_video as make_video
from skyquery.store.catalog import Catalog

Cli = Callable[..., tuple[int, str, str]]


@pytest.fixture()
def flight_dir(tmp_path: Path, test_data: Path) -> Path:
    """tests/data/flightdir_basic with a fresh 2 s video."""
    d = tmp_path / "flight"
    shutil.copytree(test_data / "flightdir_basic", d)
    make_video(d / "video.mp4")
    return d


def test_ingest_dir_then_again(cli: Cli, flight_dir: Path, tmp_path: Path) -> None:
    """The first ingest stores the flight; the second says 'already stored' (exit 0 both)."""
    db = tmp_path / "p.duckdb"
    code, out, _ = cli("ingest", flight_dir, "--store", db)
    assert code == 0
    assert out.strip() == (
        f"stored flight flightdir_basic in {db}: 11 telemetry rows, video 64x48 px, "
        "20 frames at 10 fps (2 s)"
    )
    code, out, _ = cli("ingest", flight_dir, "--store", db)
    assert (code, out.strip()) == (0, f"flight flightdir_basic already stored in {db}")


def test_ingest_default_store(
    cli: Cli, flight_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without --store the catalog is ./skyquery.duckdb."""
    monkeypatch.chdir(tmp_path)
    assert cli("ingest", flight_dir)[0] == 0
    with Catalog.open(tmp_path / "skyquery.duckdb", read_only=True) as cat:
        assert [r.id for r in cat.list_flights()] == ["flightdir_basic"]


def test_ingest_corrupt_video_is_one_line_error(cli: Cli, flight_dir: Path, tmp_path: Path) -> None:
    """A corrupt video exits 2 with one 'error:' line naming the video; nothing is stored."""
    (flight_dir / "video.mp4").write_bytes(np.random.default_rng(3).bytes(2048))
    db = tmp_path / "p.duckdb"
    code, out, err = cli("ingest", flight_dir, "--store", db)
    assert code == 2 and out == ""
    [line] = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert line == (
        f"error: expected a video file that PyAV/FFmpeg can decode at {flight_dir / 'video.mp4'}, "
        "got: Invalid data found when processing input"
    )
    assert "Traceback" not in err and "Errno" not in err
    assert not db.exists()  # checks run before the store is even opened


def test_ingest_conflict_exit_2(cli: Cli, flight_dir: Path, tmp_path: Path) -> None:
    """Other content under a stored flight id exits 2 naming flight.json."""
    db = tmp_path / "p.duckdb"
    assert cli("ingest", flight_dir, "--store", db)[0] == 0
    j = json.loads((flight_dir / "flight.json").read_text())
    j["drone"] = "someone-else"
    (flight_dir / "flight.json").write_text(json.dumps(j))
    code, _, err = cli("ingest", flight_dir, "--store", db)
    assert code == 2
    assert f"error: flight 'flightdir_basic' from {flight_dir / 'flight.json'}" in err
    assert "with different content" in err


def test_ingest_bare_video(cli: Cli, flight_dir: Path, tmp_path: Path) -> None:
    """A video with --telemetry is stored under its stem, with the camera from --fov."""
    db = tmp_path / "p.duckdb"
    code, out, err = cli(
        "ingest",
        flight_dir / "video.mp4",
        "--telemetry",
        flight_dir / "telemetry.csv",
        "--drone",
        "m3",
        "--fov",
        "80",
        "--store",
        db,
    )
    assert code == 0, err
    assert out.startswith("stored flight video in ")
    with Catalog.open(db, read_only=True) as cat:
        f = cat.get_flight("video")
    assert (f.drone, f.region.name, f.region.anchor_lat, f.start_t) == (
        "m3",
        "video",
        50.11,
        1700000000.0,
    )
    assert f.camera.fov_x_deg == pytest.approx(80.0, abs=1e-9)


def test_ingest_half_anchor_is_usage_error(cli: Cli, flight_dir: Path, tmp_path: Path) -> None:
    """--anchor-lon without --anchor-lat exits 2 saying which one is missing."""
    code, _, err = cli(
        "ingest",
        flight_dir / "video.mp4",
        "--telemetry",
        flight_dir / "telemetry.csv",
        "--anchor-lon",
        "8.0",
        "--store",
        tmp_path / "p.duckdb",
    )
    assert code == 2
    assert (
        "error: expected both --anchor-lon and --anchor-lat or neither, got only --anchor-lon"
        in err
    )


def test_export_geojson(cli: Cli, flight_dir: Path, tmp_path: Path) -> None:
    """skyquery export writes the telemetry as GeoJSON points at the input lon/lat."""
    db = tmp_path / "p.duckdb"
    assert cli("ingest", flight_dir, "--store", db)[0] == 0
    out = tmp_path / "t.geojson"
    code, stdout, _ = cli(
        "export",
        "--store",
        db,
        "--table",
        "telemetry",
        "--flight",
        "flightdir_basic",
        "--format",
        "geojson",
        "--out",
        out,
    )
    assert (code, stdout.strip()) == (0, f"wrote 11 telemetry rows to {out}")
    coords = [f["geometry"]["coordinates"] for f in json.loads(out.read_text())["features"]]
    assert coords[10] == pytest.approx([8.68, 50.111], abs=1e-9)


@pytest.mark.parametrize("command", ["ingest", "export"])
def test_help_has_example(cli: Cli, command: str) -> None:
    """Each command's help carries an Example: block."""
    code, out, _ = cli(command, "--help")
    assert code == 0 and "Example:" in out and f"skyquery {command}" in out


def test_ingest_real_dji_srt(cli: Cli, shared_data: Path, tmp_path: Path) -> None:
    """A real DJI Air 2S SRT (17 blocks, 30 fps) ingests with a 17-frame video beside it."""
    video = make_video(tmp_path / "DJI_0001.MP4", n_frames=17, fps=30)
    srt = shared_data / "telemetry" / "dji_srt" / "air2s.srt"
    db = tmp_path / "p.duckdb"
    code, out, err = cli("ingest", video, "--telemetry", srt, "--fov", "84", "--store", db)
    assert code == 0, err
    assert out.startswith("stored flight DJI_0001 in ")
    with Catalog.open(db, read_only=True) as cat:
        f = cat.get_flight("DJI_0001")
        tel = cat.get_telemetry("DJI_0001")
        loc = cat.get_telemetry_local("DJI_0001")
    # Values read by hand from air2s.srt: block 1 and block 17.
    assert (f.region.anchor_lon, f.region.anchor_lat) == (2.234156, 41.424724)
    assert len(tel) == 17
    assert (tel.lat[16], tel.lon[16]) == (41.424730, 2.234102)
    # Block 17 is 0.000054 deg west and 0.000006 deg north of block 1:
    # x = N cos(phi) dlambda = -4.5140 m, y = M dphi = 0.6664 m on WGS84.
    assert loc["x_m"][16] == pytest.approx(-4.5140, abs=1e-3)
    assert loc["y_m"][16] == pytest.approx(0.6664, abs=1e-3)


#: 2023-05-21 14:30:15 UTC: 2023-01-01 is 1672531200, plus 140 days, plus 52215 s.
T_2023 = 1684679415.0


def _lines(err: str, prefix: str) -> list[str]:
    """The stderr lines that start with ``prefix`` (the progress bar writes there too)."""
    return [ln for ln in err.splitlines() if ln.startswith(prefix)]


def _video(path: Path, creation_time: str | None = None, n_frames: int = 20) -> Path:
    """A 64x48 video of ``n_frames`` at 10 fps; its container says when it was made, if given."""
    import av

    with av.open(str(path), "w") as c:
        if creation_time is not None:
            c.metadata["creation_time"] = creation_time
        s = c.add_stream("libx264", rate=10)
        s.width, s.height, s.pix_fmt = 64, 48, "yuv420p"
        for i in range(n_frames):
            img = np.full((48, 64, 3), (10 * i) % 256, dtype=np.uint8)
            for pkt in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                c.mux(pkt)
        for pkt in s.encode():
            c.mux(pkt)
    return path


def test_ingest_telemetry_warning_is_one_line(cli: Cli, test_data: Path, tmp_path: Path) -> None:
    """A truncated SRT block is one 'warning:' line, not a Python warning with a source path."""
    video = make_video(tmp_path / "DJI_0001.MP4")
    srt = tmp_path / "DJI_0001.SRT"
    shutil.copy(test_data / "srt_truncated_last_block.SRT", srt)
    db = tmp_path / "p.duckdb"
    code, _, err = cli(
        "ingest", video, "--telemetry", srt, "--start", "2023-05-21T14:30:15Z", "--store", db
    )
    assert code == 0, err
    assert _lines(err, "warning:") == [
        f"warning: {srt}: skipped 1 of 3 SRT blocks without a usable GPS position or time "
        "(blocks 3)"
    ]
    assert "TelemetryWarning" not in err and "warnings.warn" not in err
    with Catalog.open(db, read_only=True) as cat:
        assert cat.get_flight("DJI_0001").start_t == T_2023
        assert cat.get_telemetry("DJI_0001").t.tolist() == [T_2023, T_2023 + 1.0]


def test_ingest_relative_clock_says_so(cli: Cli, test_data: Path, tmp_path: Path) -> None:
    """A dateless SRT with no start anywhere is stored on a relative clock, with one warning."""
    video = make_video(tmp_path / "DJI_0001.MP4")
    srt = tmp_path / "DJI_0001.SRT"
    shutil.copy(test_data / "srt_no_date.SRT", srt)
    db = tmp_path / "p.duckdb"
    code, _, err = cli("ingest", video, "--telemetry", srt, "--store", db)
    assert code == 0, err
    [line] = _lines(err, "warning:")
    assert line.startswith(f"warning: {srt}: expected a date in the file") and "--start" in line
    with Catalog.open(db, read_only=True) as cat:
        f = cat.get_flight("DJI_0001")
        tel = cat.get_telemetry("DJI_0001")
    assert (f.start_t, f.extra, tel.clock, tel.t.tolist()) == (
        0.0,
        {"clock": "relative"},
        "relative",
        [0.0, 1.0, 2.0],
    )


def test_ingest_takes_the_start_from_the_video(cli: Cli, test_data: Path, tmp_path: Path) -> None:
    """A dateless SRT takes frame 0's time from the video's creation time, with no warning."""
    video = _video(tmp_path / "clip.mp4", "2023-05-21T14:30:15Z")
    srt = tmp_path / "clip.SRT"
    shutil.copy(test_data / "srt_no_date.SRT", srt)
    db = tmp_path / "p.duckdb"
    code, _, err = cli("ingest", video, "--telemetry", srt, "--store", db)
    assert code == 0, err
    assert _lines(err, "warning:") == []
    with Catalog.open(db, read_only=True) as cat:
        assert cat.get_flight("clip").start_t == T_2023
        assert cat.get_telemetry("clip").t.tolist() == [T_2023, T_2023 + 1, T_2023 + 2]


def test_ingest_telemetry_short_of_the_video(cli: Cli, test_data: Path, tmp_path: Path) -> None:
    """Telemetry to 2 s for a 5 s video is one error line with both spans; no store is made."""
    video = _video(tmp_path / "DJI_0001.MP4", n_frames=50)
    srt = tmp_path / "DJI_0001.SRT"
    shutil.copy(test_data / "srt_no_date.SRT", srt)
    db = tmp_path / "p.duckdb"
    code, out, err = cli(
        "ingest", video, "--telemetry", srt, "--start", "1684679415", "--store", db
    )
    assert (code, out) == (2, "")
    assert _lines(err, "error:") == [
        f"error: telemetry {srt} covers 0.000 s to 2.000 s from the first frame, but the video "
        f"{video.resolve()} runs 0 s to 5.000 s (tolerance 1 s)"
    ]
    assert _lines(err, "warning:") == [] and not db.exists()


def test_ingest_truncated_srt_with_no_usable_block(cli: Cli, tmp_path: Path) -> None:
    """An SRT cut inside its first block is one error line naming it; no store is made."""
    video = make_video(tmp_path / "DJI_0001.MP4")
    srt = tmp_path / "DJI_0001.SRT"
    srt.write_text("1\n00:00:00,000 --> 00:00:01,000\nF/3.2, SS 160, ISO 100, GPS (8.20", "utf-8")
    db = tmp_path / "p.duckdb"
    code, _, err = cli("ingest", video, "--telemetry", srt, "--store", db)
    assert code == 2
    assert _lines(err, "error:") == [
        f"error: {srt}: expected at least one SRT block with a GPS position and a time, "
        "found none in 1 block"
    ]
    assert not db.exists()


def test_ingest_bare_video_options_need_telemetry(
    cli: Cli, flight_dir: Path, tmp_path: Path
) -> None:
    """--drone with a flight directory is refused (flight.json decides), not silently ignored."""
    db = tmp_path / "p.duckdb"
    code, _, err = cli("ingest", flight_dir, "--drone", "m3", "--store", db)
    assert code == 2
    assert err.splitlines() == [
        f"error: expected --drone only with --telemetry (a bare video), got it with the flight "
        f"directory {flight_dir}"
    ]
    assert not db.exists()


def test_ingest_store_that_is_a_folder(cli: Cli, flight_dir: Path, tmp_path: Path) -> None:
    """--store naming a folder is one error line before any work; the folder is untouched."""
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "thesis.txt").write_text("mine\n")
    code, _, err = cli("ingest", flight_dir, "--store", folder)
    assert code == 2
    assert err.splitlines() == [f"error: expected a store file at {folder}, got a folder"]
    assert [p.name for p in folder.iterdir()] == ["thesis.txt"]


def test_ingest_refuses_a_partial_flight_dir(cli: Cli, flight_dir: Path, tmp_path: Path) -> None:
    """A writer's unfinished .NAME.partial-PID folder is refused; no store is made."""
    partial = flight_dir.rename(tmp_path / ".flight.partial-4242")
    db = tmp_path / "p.duckdb"
    code, _, err = cli("ingest", partial, "--store", db)
    assert code == 2
    [line] = _lines(err, "error:")
    assert str(partial) in line and "unfinished" in line
    assert not db.exists()


@pytest.fixture()
def stored_db(cli: Cli, flight_dir: Path, tmp_path: Path) -> Path:
    """A store holding flightdir_basic."""
    db = tmp_path / "p.duckdb"
    assert cli("ingest", flight_dir, "--store", db)[0] == 0
    return db


def test_export_out_folder_is_one_error_line(cli: Cli, stored_db: Path, tmp_path: Path) -> None:
    """--out naming a folder exits 2 with one error line and writes nothing into it."""
    folder = tmp_path / "out"
    folder.mkdir()
    code, out, err = cli("export", "--store", stored_db, "--table", "telemetry", "--out", folder)
    assert (code, out) == (2, "")
    assert err.splitlines() == [f"error: expected --out to name a file, got the folder {folder}"]
    assert list(folder.iterdir()) == []


def test_export_into_a_missing_folder_creates_it(cli: Cli, stored_db: Path, tmp_path: Path) -> None:
    """--out inside missing folders creates them and writes the 11 telemetry rows."""
    out = tmp_path / "a" / "b" / "t.csv"
    code, stdout, _ = cli(
        "export", "--store", stored_db, "--table", "telemetry", "--format", "csv", "--out", out
    )
    assert (code, stdout.strip()) == (0, f"wrote 11 telemetry rows to {out}")
    assert len(out.read_text().splitlines()) == 12  # header + 11 rows
    assert sorted(p.name for p in out.parent.iterdir()) == ["t.csv"]  # no temporary left


def test_export_existing_file_needs_overwrite(cli: Cli, stored_db: Path, tmp_path: Path) -> None:
    """An existing --out file is kept unless --overwrite is given."""
    out = tmp_path / "t.geojson"
    out.write_text("a user's file\n")
    args = ("export", "--store", stored_db, "--table", "telemetry", "--out", out)
    code, _, err = cli(*args)
    assert code == 2
    assert err.splitlines() == [
        f"error: expected --out to name a new file, got the existing file {out} "
        "(give --overwrite to replace it)"
    ]
    assert out.read_text() == "a user's file\n"
    assert cli(*args, "--overwrite")[0] == 0
    assert len(json.loads(out.read_text())["features"]) == 11


def test_export_unknown_table_lists_the_known(cli: Cli, stored_db: Path, tmp_path: Path) -> None:
    """--table nope is one error line listing telemetry, frames and detections; nothing written."""
    out = tmp_path / "x" / "t.csv"
    code, _, err = cli("export", "--store", stored_db, "--table", "nope", "--out", out)
    assert code == 2
    assert err.splitlines() == [
        "error: export table must be one of telemetry, frames, detections, got 'nope'"
    ]
    assert not (tmp_path / "x").exists()
