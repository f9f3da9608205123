"""Ingest: idempotent by flight id, all-or-nothing, and bad input leaves the store untouched."""

from __future__ import annotations

import json
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from media_helpers import write_test_video
from skyquery.errors import (
    FlightConflictError,
    FlightFormatError,
    ParamError,
    StoreError,
    TelemetryCoverageError,
    VideoError,
)
from skyquery.flight.model import Flight, Telemetry
from skyquery.store.catalog import Catalog
from skyquery.store.ingest import (
    IngestParams,
    flight_from_video,
    ingest_flight,
    ingest_flight_dir,
)

FlightDirMaker = Callable[[str], Path]
KilledCli = Callable[..., "subprocess.CompletedProcess[str]"]
TABLES = ("regions", "flights", "telemetry", "telemetry_extra", "frames", "detections")


def snapshot(db: Path) -> dict[str, pa.Table]:
    """Every table's full contents, in a fixed order."""
    with Catalog.open(db, read_only=True) as cat:
        return {t: cat.query(f"SELECT * FROM {t} ORDER BY ALL") for t in TABLES}


def counts(db: Path) -> dict[str, int]:
    """Rows per table."""
    return {t: v.num_rows for t, v in snapshot(db).items()}


def test_ingest_flight_dir(tmp_path: Path, flight_dir: FlightDirMaker) -> None:
    """A flight directory is stored: one flight row, 11 telemetry rows, the video's metadata."""
    d = flight_dir("f")
    db = tmp_path / "p.duckdb"
    with Catalog.open(db) as cat:
        r = ingest_flight_dir(cat, d)
        assert (r.flight_id, r.status, r.telemetry_rows) == ("flightdir_basic", "stored", 11)
        m = r.media
        assert (m.kind, m.fps, m.frame_count, m.duration_s) == ("video", 10.0, 20, 2.0)
        assert (m.width_px, m.height_px, m.path) == (64, 48, str(d / "video.mp4"))
        [rec] = cat.list_flights()
        assert rec.telemetry_path == str(d / "telemetry.csv")
        assert cat.get_telemetry("flightdir_basic").yaw_deg[10] == 90.0
    assert counts(db) == {
        "regions": 1,
        "flights": 1,
        "telemetry": 11,
        "telemetry_extra": 0,
        "frames": 0,
        "detections": 0,
    }


def test_ingest_twice_is_already_stored(tmp_path: Path, flight_dir: FlightDirMaker) -> None:
    """Same content again, even from a moved directory: 'already stored', no writes."""
    d = flight_dir("f")
    db = tmp_path / "p.duckdb"
    with Catalog.open(db) as cat:
        ingest_flight_dir(cat, d)
    before = snapshot(db)
    moved = tmp_path / "moved"
    shutil.move(d, moved)
    with Catalog.open(db) as cat:
        assert ingest_flight_dir(cat, moved).status == "already stored"
    after = snapshot(db)
    assert all(after[t].equals(before[t]) for t in TABLES)


def _edit_json(key: str, value: object) -> Callable[[Path], None]:
    def f(d: Path) -> None:
        j = json.loads((d / "flight.json").read_text())
        j[key] = value
        (d / "flight.json").write_text(json.dumps(j))

    return f


def _corrupt_video(d: Path) -> None:
    (d / "video.mp4").write_bytes(np.random.default_rng(7).bytes(4096))


def _no_video(d: Path) -> None:
    (d / "video.mp4").unlink()


def _short_telemetry(d: Path) -> None:
    lines = (d / "telemetry.csv").read_text().splitlines()
    (d / "telemetry.csv").write_text("\n".join(lines[:6]) + "\n")  # 0.0 .. 0.8 s of 2.0 s


def _late_telemetry(d: Path) -> None:
    _edit_json("start_t", 1699999998.0)(d)  # video 2 s before the first sample


def _moved_region(d: Path) -> None:
    j = json.loads((d / "flight.json").read_text())
    j["id"] = "other"
    j["region"]["lon"] = 9.0
    (d / "flight.json").write_text(json.dumps(j))


def _simulated_short_video(d: Path) -> None:
    # An interrupted simulation: flight.json and telemetry for 2 s, but 0.5 s of video.
    _edit_json("extra", {"simulator": {"world_seed": 0, "seed": 0}})(d)
    write_test_video(d / "video.mp4", n_frames=5)


def _layer_without_world_file(d: Path) -> None:
    (d / "layers").mkdir()
    (d / "layers" / "roads.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(20))


BAD_INPUTS = [
    (
        _simulated_short_video,
        TelemetryCoverageError,
        r"expected the video .*video\.mp4 to run as long as telemetry .*telemetry\.csv "
        r"\(2\.000 s from the first frame, tolerance 1 s\), got 0\.500 s",
    ),
    (_layer_without_world_file, ParamError, r"expected a world file roads\.pgw beside layer"),
    (_no_video, FlightFormatError, r"expected a video \(video\.mp4\).*found neither"),
    (_corrupt_video, VideoError, r"video .*video\.mp4"),
    (
        _short_telemetry,
        TelemetryCoverageError,
        r"telemetry .*telemetry\.csv covers 0\.000 s to 0\.800 s",
    ),
    (
        _late_telemetry,
        TelemetryCoverageError,
        r"covers 2\.000 s to 4\.000 s .* runs 0 s to 2\.000 s",
    ),
    (
        _edit_json("drone", "other-drone"),
        FlightConflictError,
        r"flight 'flightdir_basic' from .*flight\.json is already in store",
    ),
    (_moved_region, StoreError, r"region 'demo' is anchored at \(8\.68, 50\.11\) in store"),
]


@pytest.mark.parametrize(("mutate", "error", "message"), BAD_INPUTS)
def test_bad_input_leaves_store_unchanged(
    tmp_path: Path,
    flight_dir: FlightDirMaker,
    mutate: Callable[[Path], None],
    error: type[Exception],
    message: str,
) -> None:
    """Each bad input raises its error naming the file, and the stored flight is unchanged."""
    db = tmp_path / "p.duckdb"
    with Catalog.open(db) as cat:
        ingest_flight_dir(cat, flight_dir("good"))
    before = snapshot(db)
    bad = flight_dir("bad")
    mutate(bad)
    with Catalog.open(db) as cat, pytest.raises(error, match=message):
        ingest_flight_dir(cat, bad)
    after = snapshot(db)
    assert all(after[t].equals(before[t]) for t in TABLES)


@pytest.mark.parametrize(
    ("kill_after", "held"),
    [
        ("INSERT INTO telemetry", "telemetry=22 flights=1"),
        ("INSERT INTO flights", "telemetry=22 flights=2"),
    ],
)
def test_killed_ingest_leaves_store_consistent(
    tmp_path: Path, flight_dir: FlightDirMaker, killed_cli: KilledCli, kill_after: str, held: str
) -> None:
    """A process killed mid-transaction leaves no partial flight, and a rerun completes it."""
    db = tmp_path / "p.duckdb"
    first = flight_dir("first")
    j = json.loads((first / "flight.json").read_text())
    j["id"] = "earlier"
    (first / "flight.json").write_text(json.dumps(j))
    with Catalog.open(db) as cat:
        ingest_flight_dir(cat, first)
    before = snapshot(db)
    d = flight_dir("f")
    killed = killed_cli(kill_after, "ingest", d, "--store", db)
    # The child died holding the new flight's rows in its open transaction ...
    assert killed.returncode == 75, killed.stderr
    assert killed.stderr.splitlines()[-1] == f"killed after {kill_after!r}: {held}"
    # ... and none of them reached the file.
    after = snapshot(db)
    assert all(after[t].equals(before[t]) for t in TABLES)
    with Catalog.open(db) as cat:
        assert ingest_flight_dir(cat, d).status == "stored"
        assert ingest_flight_dir(cat, d).status == "already stored"
    assert counts(db)["telemetry"] == 22 and counts(db)["flights"] == 2


def test_partial_flight_row_is_cleaned_up(
    cat: Catalog, flight: Flight, telemetry: Telemetry, video_2s: Path
) -> None:
    """A flight left 'ingesting' (with stray rows) is invisible; the next ingest replaces it."""
    with cat.transaction() as cur:
        cur.execute(
            "INSERT INTO flights (id, drone, region, start_t, flight_json, content_hash, status, "
            "created_t) VALUES ('flightdir_basic', '', 'demo', 0, '{}', 'x', 'ingesting', 0)"
        )
        cur.execute("INSERT INTO telemetry VALUES ('flightdir_basic', 1, 8, 50, 0, 0, 0, 0, 0)")
    assert cat.list_flights() == [] and not cat.has_flight("flightdir_basic")
    assert ingest_flight(cat, flight, telemetry, video_2s).status == "stored"
    assert len(cat.get_telemetry("flightdir_basic")) == 11
    assert [r.status for r in cat.list_flights(include_incomplete=True)] == ["complete"]


def test_flight_from_bare_video(telemetry: Telemetry, video_2s: Path) -> None:
    """A bare video's flight: id = file stem, anchor = first fix, frame 0 = first sample."""
    f = flight_from_video(video_2s, telemetry, drone="m3", fov_x_deg=80.0)
    assert (f.id, f.drone, f.region.name) == ("video", "m3", "video")
    assert (f.region.anchor_lon, f.region.anchor_lat) == (8.68, 50.11)
    assert f.start_t == 1700000000.0 and f.fps == 10.0
    assert (f.camera.width_px, f.camera.height_px) == (64, 48)
    assert f.camera.fov_x_deg == pytest.approx(80.0, abs=1e-12)
    g = flight_from_video(
        video_2s,
        telemetry,
        flight_id="x",
        region_name="demo",
        anchor_lonlat=(8.0, 50.0),
        telemetry_offset_s=0.5,
    )
    assert (g.id, g.region.name, g.region.anchor_lon, g.start_t) == ("x", "demo", 8.0, 1700000000.5)


def test_coverage_tolerance(
    cat: Catalog, flight: Flight, telemetry: Telemetry, video_2s: Path
) -> None:
    """Telemetry ending 0.4 s before the video passes at 0.5 s tolerance and fails at 0.2 s."""
    short = telemetry[telemetry.t <= 1700000001.6 + 1e-6]
    with pytest.raises(TelemetryCoverageError, match=r"covers 0\.000 s to 1\.600 s"):
        ingest_flight(cat, flight, short, video_2s, params=IngestParams(coverage_tolerance_s=0.2))
    r = ingest_flight(cat, flight, short, video_2s, params=IngestParams(coverage_tolerance_s=0.5))
    assert r.status == "stored"


def test_ingest_params_checked() -> None:
    """A negative tolerance is a ParamError."""
    with pytest.raises(ParamError, match=r"coverage_tolerance_s must be a finite number >= 0"):
        IngestParams(coverage_tolerance_s=-1.0)


def test_short_video_of_a_real_flight_log_is_fine(
    tmp_path: Path, flight_dir: FlightDirMaker
) -> None:
    """Telemetry longer than the video is normal for a flight log: only SRT/simulated must match."""
    d = flight_dir("log")
    write_test_video(d / "video.mp4", n_frames=10)  # 1 s of video, 2 s of telemetry.csv
    with Catalog.open(tmp_path / "p.duckdb") as cat:
        assert ingest_flight_dir(cat, d).media.duration_s == 1.0


def test_dateless_srt_in_a_flight_dir_starts_at_start_t(
    tmp_path: Path, flight_dir: FlightDirMaker, test_data: Path
) -> None:
    """An SRT without dates in a flight directory is put on flight.json's start_t (frame 0)."""
    d = flight_dir("srt")
    (d / "telemetry.csv").unlink()
    shutil.copy(test_data / "srt_no_date.SRT", d / "DJI_0001.SRT")
    with Catalog.open(tmp_path / "p.duckdb") as cat:
        ingest_flight_dir(cat, d)
        tel = cat.get_telemetry("flightdir_basic")
    assert tel.clock == "absolute"
    assert tel.t.tolist() == [1700000000.0, 1700000001.0, 1700000002.0]


def test_store_has_no_exit_hook() -> None:
    """No store module ends the process: crashes are injected by the tests' kill script."""
    store = Path(__file__).resolve().parents[2] / "src" / "skyquery" / "store"
    assert [p.name for p in sorted(store.glob("*.py")) if "os._exit" in p.read_text()] == []
