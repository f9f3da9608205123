"""The DuckDB catalog: schema, flights, telemetry, frames and detections round trips."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
import shapely

from skyquery.align.frames_table import FramesTable
from skyquery.errors import NotFoundError, ParamError, StoreError
from skyquery.flight.model import Flight, Telemetry
from skyquery.store.catalog import Catalog
from skyquery.store.ingest import ingest_flight

# Meridian arc from 50.11 to 50.111 deg N on WGS84, integrating
# M(phi) = a (1 - e^2) / (1 - e^2 sin^2 phi)^1.5 over phi: the local y of that point.
NORTH_111_M = 111.231193
# A 0.001 deg step east along the parallel at 50.11 N: N(phi) cos(phi) dlambda.
EAST_71_M = 71.532036


def _stored(cat: Catalog, flight: Flight, telemetry: Telemetry, video: Path) -> None:
    assert ingest_flight(cat, flight, telemetry, video).status == "stored"


def test_empty_catalog(cat: Catalog) -> None:
    """A new catalog has the core tables, no flights and schema version 1."""
    assert cat.list_flights() == []
    assert cat.list_regions() == []
    names = set(cat.query("SELECT table_name FROM information_schema.tables")["table_name"])
    assert {"regions", "flights", "telemetry", "frames", "detections"} <= {str(n) for n in names}
    assert cat.query("SELECT value FROM meta")["value"].to_pylist() == ["1"]


def test_flight_and_telemetry_round_trip(
    cat: Catalog, flight: Flight, telemetry: Telemetry, video_2s: Path
) -> None:
    """get_flight and get_telemetry return exactly what was ingested, extras included."""
    tel = Telemetry(
        t=telemetry.t,
        lon=telemetry.lon,
        lat=telemetry.lat,
        alt_m=telemetry.alt_m,
        yaw_deg=telemetry.yaw_deg,
        extra={"speed_mps": np.linspace(0.0, 5.0, 11), "pitch_deg": np.full(11, -90.0)},
    )
    _stored(cat, flight, tel, video_2s)
    assert cat.get_flight("flightdir_basic").to_dict() == flight.to_dict()
    back = cat.get_telemetry("flightdir_basic")
    for name in ("t", "lon", "lat", "alt_m", "yaw_deg"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tel, name))
    assert sorted(back.extra) == ["pitch_deg", "speed_mps"]
    np.testing.assert_array_equal(back.extra["speed_mps"], np.linspace(0.0, 5.0, 11))
    [rec] = cat.list_flights()
    assert (rec.id, rec.drone, rec.region, rec.status) == (
        "flightdir_basic",
        "sim-1",
        "demo",
        "complete",
    )
    assert (rec.fps, rec.frame_count, rec.width_px, rec.height_px) == (10.0, 20, 64, 48)
    assert rec.duration_s == 2.0
    assert [(r.name, r.anchor_lon, r.anchor_lat) for r in cat.list_regions()] == [
        ("demo", 8.68, 50.11)
    ]


def test_telemetry_local_frame(
    cat: Catalog, flight: Flight, telemetry: Telemetry, video_2s: Path
) -> None:
    """Stored x_m/y_m are the region frame: the anchor is (0, 0), 0.001 deg north is 111.231 m."""
    _stored(cat, flight, telemetry, video_2s)
    loc = cat.get_telemetry_local("flightdir_basic")
    assert abs(loc["x_m"][0]) < 1e-9 and abs(loc["y_m"][0]) < 1e-9
    assert abs(loc["x_m"][10]) < 1e-9
    assert loc["y_m"][10] == pytest.approx(NORTH_111_M, abs=1e-4)
    # DJI yaw 0 (north) is pi/2 inside; 90 (east) is 0; 45 is pi/4.
    np.testing.assert_allclose(loc["yaw_rad"][[0, 5, 10]], [np.pi / 2, np.pi / 4, 0.0], atol=1e-12)


def test_region_frame_east(flight: Flight) -> None:
    """The region frame puts 0.001 deg east of the anchor 71.532 m east (parallel arc)."""
    x, y = flight.region.to_local([8.681], [50.11])
    assert x[0] == pytest.approx(EAST_71_M, abs=1e-3)
    assert abs(y[0]) < 1e-3


def test_store_file_persists(
    tmp_path: Path, flight: Flight, telemetry: Telemetry, video_2s: Path
) -> None:
    """A file catalog keeps its flights after closing, and opens read-only."""
    db = tmp_path / "sub" / "p.duckdb"
    with Catalog.open(db) as cat:
        _stored(cat, flight, telemetry, video_2s)
    with Catalog.open(db, read_only=True) as cat:
        assert [r.id for r in cat.list_flights()] == ["flightdir_basic"]
        assert len(cat.get_telemetry("flightdir_basic")) == 11


def test_open_errors(tmp_path: Path) -> None:
    """A non-DuckDB file, or a missing file opened read-only, is a StoreError naming it."""
    junk = tmp_path / "junk.duckdb"
    junk.write_bytes(b"not a database at all" * 100)
    with pytest.raises(StoreError, match=r"store .*junk\.duckdb cannot be opened"):
        Catalog.open(junk)
    with pytest.raises(StoreError, match=r"store file at .*none\.duckdb, got a missing path"):
        Catalog.open(tmp_path / "none.duckdb", read_only=True)


def test_unknown_flight(cat: Catalog) -> None:
    """Reading or writing rows of an unknown flight is a NotFoundError."""
    with pytest.raises(NotFoundError, match=r"expected a flight 'nope' in store :memory:"):
        cat.get_flight("nope")
    with pytest.raises(NotFoundError, match="'nope'"):
        cat.get_telemetry("nope")
    with pytest.raises(NotFoundError, match="'nope'"):
        cat.put_frames("nope", FramesTable(frame_idx=[0], t=[0.0]))


def _frames(idx: list[int], method: str = "fast") -> FramesTable:
    n = len(idx)
    H = np.stack([np.eye(3) * (i + 1) for i in idx])
    H[:, 2, 2] = 1.0
    return FramesTable(
        frame_idx=np.asarray(idx),
        t=1700000000.0 + 0.1 * np.asarray(idx, dtype=float),
        x_m=np.arange(n, dtype=float),
        y_m=np.zeros(n),
        h_m=np.full(n, 60.0),
        yaw_rad=np.full(n, np.pi / 2),
        H_img_to_world=H,
        footprint=np.asarray([shapely.box(i, 0, i + 10, 8) for i in idx], dtype=object),
        align_quality=np.linspace(0.5, 1.0, n),
        align_reason=["ok"] * n,
        method=[method] * n,
    )


def test_frames_round_trip_and_upsert(
    cat: Catalog, flight: Flight, telemetry: Telemetry, video_2s: Path
) -> None:
    """put_frames/get_frames round trip; replace=False upserts by frame_idx, replace=True resets."""
    _stored(cat, flight, telemetry, video_2s)
    assert cat.put_frames("flightdir_basic", _frames([0, 1, 2])) == 3
    f = cat.get_frames("flightdir_basic")
    np.testing.assert_array_equal(f.frame_idx, [0, 1, 2])
    assert f.H_img_to_world is not None and f.footprint is not None
    assert f.align_reason is not None
    assert f.H_img_to_world.shape == (3, 3, 3)
    assert f.H_img_to_world[2, 0, 0] == 3.0 and f.H_img_to_world[2, 2, 2] == 1.0
    assert f.footprint[1].equals(shapely.box(1, 0, 11, 8))
    assert list(f.align_reason) == ["ok"] * 3
    # Frames 2..3 from a second segment: 2 is replaced, 3 added, 0..1 kept.
    cat.put_frames("flightdir_basic", _frames([2, 3], method="seg2"), replace=False)
    f = cat.get_frames("flightdir_basic")
    np.testing.assert_array_equal(f.frame_idx, [0, 1, 2, 3])
    assert f.method is not None
    assert list(f.method) == ["fast", "fast", "seg2", "seg2"]
    cat.put_frames("flightdir_basic", FramesTable(frame_idx=[7], t=[1700000000.7]))
    f = cat.get_frames("flightdir_basic")
    np.testing.assert_array_equal(f.frame_idx, [7])
    assert f.H_img_to_world is not None and f.footprint is not None
    assert np.all(np.isnan(f.H_img_to_world)) and f.footprint[0] is None


def test_frames_with_some_columns(
    cat: Catalog, flight: Flight, telemetry: Telemetry, video_2s: Path
) -> None:
    """A table with only some optional columns is stored; the others come back NaN."""
    _stored(cat, flight, telemetry, video_2s)
    cat.put_frames("flightdir_basic", FramesTable(frame_idx=[4, 5], t=[1.0, 2.0], h_m=[50.0, 51.0]))
    f = cat.get_frames("flightdir_basic")
    np.testing.assert_array_equal(f.h_m, [50.0, 51.0])
    assert f.x_m is not None and np.all(np.isnan(f.x_m))


@pytest.mark.parametrize(
    ("cols", "error", "message"),
    [
        ({"t": [0.0]}, TypeError, r"missing 1 required positional argument: 'frame_idx'"),
        ({"frame_idx": [0], "t": [0.0], "bogus": [1]}, TypeError, r"keyword argument 'bogus'"),
        ({"frame_idx": [0, 1], "t": [0.0]}, ParamError, r"expected columns of one length"),
        ({"frame_idx": [1, 1], "t": [0.0, 0.1]}, ParamError, r"unique 'frame_idx' values"),
        ({"frame_idx": [0], "t": ["noon"]}, ParamError, r"column 't' cannot be read as double"),
    ],
)
def test_bad_frames(cols: dict[str, object], error: type[Exception], message: str) -> None:
    """Malformed frame columns never make a FramesTable (so nothing reaches the store)."""
    with pytest.raises(error, match=message):
        FramesTable(**cols)  # type: ignore[arg-type]


def _dets(n: int, frame: int = 0) -> dict[str, object]:
    return {
        "frame_idx": np.full(n, frame),
        "t": np.full(n, 1700000000.0),
        "cls": ["car"] * n,
        "score": np.linspace(0.5, 0.9, n),
        "xmin_m": np.arange(n, dtype=float),
        "ymin_m": np.zeros(n),
        "xmax_m": np.arange(n, dtype=float) + 4.0,
        "ymax_m": np.full(n, 2.0),
        "xmin_px": np.zeros(n),
        "ymin_px": np.zeros(n),
        "xmax_px": np.full(n, 8.0),
        "ymax_px": np.full(n, 4.0),
        "model": ["m1"] * n,
    }


def test_detections_round_trip(
    cat: Catalog, flight: Flight, telemetry: Telemetry, video_2s: Path
) -> None:
    """Detections get unique increasing ids; replace drops old rows, append keeps them."""
    _stored(cat, flight, telemetry, video_2s)
    ids1 = cat.put_detections("flightdir_basic", _dets(3))
    np.testing.assert_array_equal(ids1, [1, 2, 3])
    ids2 = cat.put_detections("flightdir_basic", _dets(2, frame=1), replace=False)
    np.testing.assert_array_equal(ids2, [4, 5])
    d = cat.get_detections("flightdir_basic")
    np.testing.assert_array_equal(d["id"], [1, 2, 3, 4, 5])
    np.testing.assert_array_equal(d["frame_idx"], [0, 0, 0, 1, 1])
    assert list(d["cls"]) == ["car"] * 5 and d["polygon"][0] is None
    np.testing.assert_allclose(d["score"][:3], [0.5, 0.7, 0.9])
    poly = _dets(1)
    poly["polygon"] = np.asarray([shapely.Polygon([(0, 0), (4, 0), (4, 2)])], dtype=object)
    ids3 = cat.put_detections("flightdir_basic", poly)
    np.testing.assert_array_equal(ids3, [6])
    d = cat.get_detections("flightdir_basic")
    assert len(d["id"]) == 1 and d["polygon"][0].equals(shapely.Polygon([(0, 0), (4, 0), (4, 2)]))


def test_reads_see_a_snapshot_while_a_write_is_open(
    tmp_path: Path, flight: Flight, telemetry: Telemetry, video_2s: Path
) -> None:
    """A read in another thread runs (no lock) and sees committed rows only during a write."""
    with Catalog.open(tmp_path / "p.duckdb") as cat:
        _stored(cat, flight, telemetry, video_2s)
        cat.put_frames("flightdir_basic", _frames([0, 1]))
        seen: list[int] = []
        with cat.transaction() as cur:
            cur.execute("DELETE FROM frames")
            t = threading.Thread(target=lambda: seen.append(len(cat.get_frames("flightdir_basic"))))
            t.start()
            t.join(timeout=10)
            assert not t.is_alive()
        assert seen == [2]
        assert len(cat.get_frames("flightdir_basic")) == 0
