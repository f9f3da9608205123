"""`skyquery run` runs programs flight by flight and writes GeoJSON, Parquet and CSV."""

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
    """Each named dataframe becomes .geojson, .parquet and .csv; stdout lists the counts."""
    prog, det, foot = _inputs(tmp_path)
    out = tmp_path / "out"
    code, stdout, _ = cli("run", prog, "--detections", det, "--footprints", foot, "--out", out)
    assert code == 0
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
