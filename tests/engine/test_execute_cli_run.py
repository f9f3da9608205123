"""`skyquery run` runs programs flight by flight and writes Parquet (GeoJSON, CSV on request)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pyarrow.parquet as pq

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _engine_world import parking_world


def _inputs(tmp_path: Path) -> tuple[Path, Path, Path]:
    ctx = parking_world(n_flights=2)
    det = tmp_path / "det.parquet"
    foot = tmp_path / "foot.parquet"
    pq.write_table(ctx.detections.table.to_arrow(), det)  # type: ignore[attr-defined]
    pq.write_table(ctx.footprints.table.to_arrow(), foot)  # type: ignore[attr-defined]
    prog = tmp_path / "parking.sky"
    prog.write_text(
        "cars = ObjectDetection(Video, 'groundtruth')\n"
        "parked = Select(Merge(Select(ObjectTracking(cars), displacement < 3)), duration > 120)\n"
        "raw = ToMatrix(parked, Count, 10)\n"
    )
    return prog, det, foot


def test_run_writes_every_dataframe(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """With --format, each named dataframe becomes .geojson, .parquet and .csv; stdout lists
    the counts."""
    prog, det, foot = _inputs(tmp_path)
    out = tmp_path / "out"
    fmts = ("--format", "parquet,geojson,csv", "--anchor", "8.68,50.11")
    code, stdout, err = cli("run", prog, "--detections", det, "--footprints", foot, "--out", out,
                            *fmts)  # fmt: skip
    assert code == 0, err
    assert stdout.splitlines() == [
        "cars\tDetections\t240",
        "parked\tSequences\t1",
        "raw\tMatrix\t32",
    ]
    gj = json.loads((out / "parked.geojson").read_text())
    assert gj["features"][0]["properties"]["duration_s"] == 3659.0
    assert pq.read_table(out / "raw.parquet").num_rows == 32
    assert len((out / "raw.csv").read_text().splitlines()) == 33


def test_run_needs_a_detection_source(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Without --detections or --groundtruth, run says so and exits 2."""
    prog, _, _ = _inputs(tmp_path)
    code, _, err = cli("run", prog, "--out", tmp_path / "o")
    assert code == 2
    assert (
        err.strip() == "error: expected --detections FILE.parquet or --groundtruth DIR, got neither"
    )


def test_check_reports_type_errors(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """skyquery check now type-checks: Select on detections is a located error, exit 2."""
    p = tmp_path / "bad.sky"
    p.write_text("cars = ObjectDetection(Video, 'm')\ns = Select(cars, length > 3)\n")
    code, _, err = cli("check", p)
    assert code == 2
    assert (
        err.splitlines()[0]
        == f"error: {p}:2:12: Select expects Sequences, got Detections from 'cars'"
    )


def test_run_writes_only_parquet_by_default(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Without --format, run writes NAME.parquet (and a Sequences' detections) and nothing else."""
    prog, det, foot = _inputs(tmp_path)
    out = tmp_path / "out"
    code, _, err = cli("run", prog, "--detections", det, "--footprints", foot, "--out", out)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == [
        ".skyquery-run.json", "cars.parquet", "parked.detections.parquet", "parked.parquet",
        "raw.parquet",
    ]  # fmt: skip


def test_run_geojson_keeps_the_map_columns(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """GeoJSON properties are the map's columns: no detection-id lists, paths or pixel boxes."""
    prog, det, foot = _inputs(tmp_path)
    out = tmp_path / "out"
    code, _, err = cli("run", prog, "--detections", det, "--footprints", foot, "--out", out,
                       "--format", "geojson", "--anchor", "8.68,50.11")  # fmt: skip
    assert code == 0, err
    parked = json.loads((out / "parked.geojson").read_text())["features"][0]["properties"]
    assert sorted(parked) == sorted(["id", "flight_id", "cls", "start_t", "end_t", "duration_s",
                                     "length", "displacement_m"])  # fmt: skip
    car = json.loads((out / "cars.geojson").read_text())["features"][0]["properties"]
    assert sorted(car) == sorted(["id", "flight_id", "frame_idx", "t", "cls", "score", "model"])
    cell = json.loads((out / "raw.geojson").read_text())["features"][0]["properties"]
    assert sorted(cell) == ["flight_id", "i", "j", "t", "value"]
    assert not (out / "raw.parquet").exists()


def test_run_detections_need_footprints(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """--detections without --footprints is one error line (it used to find nothing)."""
    prog, det, _ = _inputs(tmp_path)
    code, _, err = cli("run", prog, "--detections", det, "--out", tmp_path / "o")
    assert code == 2
    assert err.startswith("error: expected --footprints FRAMES.parquet with --detections")
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "o").exists()
