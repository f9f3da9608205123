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
    assert str(flight_dir / "video.mp4") in line
    assert "Traceback" not in err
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
