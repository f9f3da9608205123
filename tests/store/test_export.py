"""Export: GeoJSON (RFC 7946), GeoParquet 1.0 and CSV in WGS84 lon/lat."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest
import shapely

from skyquery.align.frames_table import FramesTable
from skyquery.errors import NotFoundError, ParamError
from skyquery.flight.model import Flight, Telemetry
from skyquery.store.catalog import Catalog
from skyquery.store.export import export_rows, export_table
from skyquery.store.ingest import ingest_flight

FID = "flightdir_basic"


@pytest.fixture()
def stored(cat: Catalog, flight: Flight, telemetry: Telemetry, video_2s: Path) -> Catalog:
    """A catalog with the basic flight, two frames and two detections."""
    ingest_flight(cat, flight, telemetry, video_2s)
    cat.put_frames(
        FID,
        FramesTable(
            frame_idx=[0, 5],
            t=[1700000000.0, 1700000000.5],
            h_m=[60.0, 60.0],
            H_img_to_world=np.stack([np.eye(3), 2 * np.eye(3)]),
            # Wound clockwise on purpose: GeoJSON output must be counter-clockwise.
            footprint=np.asarray(
                [shapely.Polygon([(0, 0), (0, 20), (30, 20), (30, 0)]), None], dtype=object
            ),
        ),
    )
    cat.put_detections(
        FID,
        {
            "frame_idx": [0, 0],
            "t": [1700000000.0, 1700000000.0],
            "cls": ["car", "person"],
            "score": [0.9, 0.6],
            "xmin_m": [1.0, 5.0],
            "ymin_m": [2.0, 6.0],
            "xmax_m": [5.0, 6.0],
            "ymax_m": [4.0, 7.0],
            "polygon": np.asarray([None, shapely.Polygon([(5, 6), (6, 6), (6, 7)])], dtype=object),
        },
    )
    return cat


def test_telemetry_geojson_points(stored: Catalog, telemetry: Telemetry, tmp_path: Path) -> None:
    """Telemetry points carry the input lon/lat (within 1e-9 deg) and the sample times."""
    out = tmp_path / "t.geojson"
    assert export_table(stored, "telemetry", out, "geojson", flight_id=FID) == 11
    fc = json.loads(out.read_text())
    assert fc["type"] == "FeatureCollection" and len(fc["features"]) == 11
    coords = np.array([f["geometry"]["coordinates"] for f in fc["features"]])
    np.testing.assert_allclose(coords[:, 0], telemetry.lon, rtol=0, atol=1e-9)
    np.testing.assert_allclose(coords[:, 1], telemetry.lat, rtol=0, atol=1e-9)
    assert fc["features"][0]["geometry"]["type"] == "Point"
    props = fc["features"][10]["properties"]
    assert props["t"] == pytest.approx(1700000002.0) and props["yaw_deg"] == 90.0
    assert props["flight_id"] == FID


def test_telemetry_track(stored: Catalog, telemetry: Telemetry) -> None:
    """With track=True a flight is one LineString through its samples in time order."""
    fc = export_rows(stored, "telemetry", track=True).to_geojson()
    [feat] = fc["features"]
    assert feat["geometry"]["type"] == "LineString"
    line = np.array(feat["geometry"]["coordinates"])
    np.testing.assert_allclose(line, np.column_stack([telemetry.lon, telemetry.lat]), atol=1e-9)
    assert feat["properties"] == {
        "flight_id": FID,
        "start_t": 1700000000.0,
        "end_t": pytest.approx(1700000002.0),
        "samples": 11,
    }


def test_frames_geojson_footprint(stored: Catalog, flight: Flight) -> None:
    """A footprint's corners are the region's lon/lat of its local corners, wound CCW."""
    fc = export_rows(stored, "frames", FID).to_geojson()
    f0, f5 = fc["features"]
    assert f5["geometry"] is None and f5["properties"]["frame_idx"] == 5
    ring = np.array(f0["geometry"]["coordinates"][0])
    lon, lat = flight.region.to_lonlat([0.0, 30.0, 30.0, 0.0], [0.0, 0.0, 20.0, 20.0])
    np.testing.assert_allclose(ring[:4], np.column_stack([lon, lat]), rtol=0, atol=1e-9)
    assert shapely.Polygon(ring).exterior.is_ccw
    assert f0["properties"]["H_img_to_world"] == [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    assert f0["properties"]["x_m"] is None  # NaN/unknown becomes null, not NaN
    assert "footprint_wkb" not in f0["properties"]


def test_detections_geometry(stored: Catalog, flight: Flight) -> None:
    """A detection exports its polygon when stored, else its world box, in lon/lat."""
    rows = export_rows(stored, "detections", FID)
    box, tri = rows.geometry
    lon, lat = flight.region.to_lonlat([1.0, 5.0], [2.0, 4.0])
    np.testing.assert_allclose(box.bounds, [lon[0], lat[0], lon[1], lat[1]], atol=1e-9)
    assert len(tri.exterior.coords) == 4
    assert list(rows.properties["cls"].to_pylist()) == ["car", "person"]


def test_geoparquet_metadata(stored: Catalog, tmp_path: Path, flight: Flight) -> None:
    """GeoParquet has a WKB geometry column and valid GeoParquet 1.0 'geo' metadata."""
    out = tmp_path / "d.parquet"
    assert export_table(stored, "detections", out, "geoparquet") == 2
    tbl = pq.read_table(out)
    geo = json.loads(tbl.schema.metadata[b"geo"])
    assert geo["version"] == "1.0.0" and geo["primary_column"] == "geometry"
    col = geo["columns"]["geometry"]
    assert col["encoding"] == "WKB" and col["geometry_types"] == ["Polygon"]
    assert col["orientation"] == "counterclockwise" and col["edges"] == "planar"
    assert col["crs"]["id"] == {"authority": "OGC", "code": "CRS84"}
    g = shapely.from_wkb(tbl["geometry"].to_pylist())
    lon, lat = flight.region.to_lonlat([1.0, 6.0], [2.0, 7.0])
    np.testing.assert_allclose(col["bbox"], [lon[0], lat[0], lon[1], lat[1]], atol=1e-9)
    np.testing.assert_allclose(shapely.total_bounds(g), col["bbox"], atol=0)
    assert tbl["cls"].to_pylist() == ["car", "person"]


def test_csv_export(stored: Catalog, tmp_path: Path) -> None:
    """CSV spreads H_img_to_world over 9 columns and writes the geometry as full-precision WKT."""
    out = tmp_path / "f.csv"
    export_table(stored, "frames", out, "csv", flight_id=FID)
    tbl = pacsv.read_csv(out)
    assert tbl.num_rows == 2
    assert tbl["H_img_to_world_0"].to_pylist() == [1.0, 2.0]
    assert tbl["H_img_to_world_8"].to_pylist() == [1.0, 2.0]
    wkt = tbl["geometry_wkt"].to_pylist()
    fp = shapely.from_wkt(wkt[0])
    rows = export_rows(stored, "frames", FID)
    assert shapely.equals_exact(fp, rows.geometry[0], tolerance=1e-12)


@pytest.mark.parametrize(
    ("table", "fmt", "error", "message"),
    [
        ("frames", "kml", ParamError, r"export format must be one of geojson, geoparquet, csv"),
        ("sequences", "csv", ParamError, r"export table must be one of telemetry, frames"),
    ],
)
def test_export_errors(
    stored: Catalog, tmp_path: Path, table: str, fmt: str, error: type[Exception], message: str
) -> None:
    """Unknown formats and tables are ParamErrors; nothing is written."""
    with pytest.raises(error, match=message):
        export_table(stored, table, tmp_path / "x", fmt)
    assert not (tmp_path / "x").exists()


def test_export_unknown_flight(stored: Catalog, tmp_path: Path) -> None:
    """Exporting an unknown flight is a NotFoundError."""
    with pytest.raises(NotFoundError, match="'nope'"):
        export_table(stored, "frames", tmp_path / "x.geojson", "geojson", flight_id="nope")


def test_failed_export_leaves_nothing(
    stored: Catalog, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A writer that fails half-way leaves no file and removes the folders the export made."""
    from skyquery.store.export import GeoRows

    def half_then_fail(self: GeoRows, path: Path) -> None:
        Path(path).write_text('{"type": "FeatureCol')
        raise OSError("disk full")

    monkeypatch.setattr(GeoRows, "to_geojson", half_then_fail)
    (tmp_path / "keep").mkdir()
    out = tmp_path / "keep" / "new" / "deeper" / "t.geojson"
    with pytest.raises(OSError, match="disk full"):
        export_table(stored, "telemetry", out, "geojson")
    assert list((tmp_path / "keep").iterdir()) == []


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: p.mkdir(), r"expected --out to name a file, got the folder"),
        (lambda p: p.write_text("mine"), r"expected --out to name a new file, got the existing"),
    ],
)
def test_export_out_checks(
    stored: Catalog, tmp_path: Path, make: Callable[[Path], object], message: str
) -> None:
    """A folder or an existing file at the output path is a ParamError before any write."""
    out = tmp_path / "t.geojson"
    make(out)
    before = out.read_text() if out.is_file() else None
    with pytest.raises(ParamError, match=message):
        export_table(stored, "telemetry", out, "geojson")
    assert (out.read_text() if out.is_file() else None) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.geojson"]
