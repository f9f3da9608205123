"""store.queries: the reads the run context makes, and no SQL on store tables outside store/."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import shapely

from skyquery.align.frames_table import FramesTable
from skyquery.errors import ParamError
from skyquery.flight.model import Flight, Telemetry
from skyquery.store.catalog import Catalog
from skyquery.store.ingest import ingest_flight
from skyquery.store.queries import (
    DETECTION_COLUMNS,
    count_rows,
    detection_models,
    frame_footprints,
    has_detections,
    model_detections,
)

SRC = Path(__file__).resolve().parents[2] / "src" / "skyquery"


def _two_flights(cat: Catalog, flight: Flight, telemetry: Telemetry, video: Path) -> None:
    """Flights a and b; a has 3 frames (frame 1 without a footprint) and detections of two
    models, b has neither frames nor detections."""
    for fid in ("a", "b"):
        ingest_flight(cat, replace(flight, id=fid), telemetry, video)
    boxes = [shapely.box(0, 0, 2, 2), shapely.box(0, 0, 1, 1), None]
    cat.put_frames(
        "a",
        FramesTable(frame_idx=np.array([2, 0, 1]), t=np.array([2.0, 0.0, 1.0]), footprint=boxes),
    )
    n = 4
    cat.put_detections("a", {
        "frame_idx": np.array([1, 0, 0, 1]), "t": np.array([1.0, 0.0, 0.0, 1.0]),
        "cls": np.full(n, "car"), "score": np.array([0.9, 0.8, 0.7, 0.6]),
        "xmin_m": np.arange(n, dtype=float), "ymin_m": np.zeros(n),
        "xmax_m": np.arange(n, dtype=float) + 1, "ymax_m": np.ones(n),
        "model": np.array(["yolo", "yolo", "rcnn", "yolo"]),
    })  # fmt: skip


def test_detection_reads(
    cat: Catalog, flight: Flight, telemetry: Telemetry, video_2s: Path
) -> None:
    """Models come sorted, a model's rows by frame then id, and an absent model is empty."""
    _two_flights(cat, flight, telemetry, video_2s)
    assert detection_models(cat) == ["rcnn", "yolo"]
    assert (has_detections(cat, "yolo"), has_detections(cat, "groundtruth")) == (True, False)
    tbl = model_detections(cat, "yolo", "a")
    assert tbl.column_names == list(DETECTION_COLUMNS)
    assert tbl["frame_idx"].to_pylist() == [0, 1, 1]
    assert tbl["score"].to_pylist() == [0.8, 0.9, 0.6]  # frame 1: ids 1 then 4
    assert tbl["xmin_px"].null_count == 3
    assert model_detections(cat, "yolo", "b").num_rows == 0
    assert model_detections(cat, "rcnn", "a")["xmin_m"].to_pylist() == [2.0]


def test_frame_footprints(
    cat: Catalog, flight: Flight, telemetry: Telemetry, video_2s: Path
) -> None:
    """Only frames with a footprint come back, by frame index; a flight without frames is empty."""
    _two_flights(cat, flight, telemetry, video_2s)
    tbl = frame_footprints(cat, "a")
    assert tbl.column_names == ["flight_id", "frame_idx", "t", "footprint_wkb"]
    assert tbl["frame_idx"].to_pylist() == [0, 2]
    areas = shapely.area(shapely.from_wkb(tbl["footprint_wkb"].to_pylist()))
    assert areas.tolist() == [1.0, 4.0]
    assert frame_footprints(cat, "b").num_rows == 0


def test_count_rows(cat: Catalog, flight: Flight, telemetry: Telemetry, video_2s: Path) -> None:
    """Row counts of the store's tables; a name that is no store table is a ParamError."""
    _two_flights(cat, flight, telemetry, video_2s)
    counts = {t: count_rows(cat, t) for t in ("regions", "flights", "frames", "detections")}
    assert counts == {"regions": 1, "flights": 2, "frames": 3, "detections": 4}
    assert count_rows(cat, "telemetry") == 2 * len(telemetry)
    with pytest.raises(ParamError, match=r"expected a store table \(regions, .*\), got 'meta; '"):
        count_rows(cat, "meta; ")


_TABLES = (
    r"(regions|flights|telemetry|telemetry_extra|frames|detections|engine_state|meta"
    r"|global_groups|region_layers)"
)
_SQL = re.compile(rf"\b(FROM|INTO|UPDATE|JOIN)\s+{_TABLES}\b")


def test_no_sql_on_store_tables_outside_store() -> None:
    """Only modules under store/ name a store table in SQL; the others call store functions."""
    found = [
        str(p.relative_to(SRC))
        for p in sorted(SRC.rglob("*.py"))
        if p.relative_to(SRC).parts[0] != "store" and _SQL.search(p.read_text())
    ]
    assert found == []
