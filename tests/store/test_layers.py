"""World layers in the store: PNG + world file per region, byte for byte, replaced by name."""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from skyquery.errors import NotFoundError, ParamError, RasterError
from skyquery.store.catalog import Catalog
from skyquery.store.ingest import ingest_flight_dir
from skyquery.store.layers import (
    export_region_layers,
    load_region_layers,
    store_flight_layers,
)

FlightDirMaker = Callable[[str], Path]
#: A world file in region metres (0.5 m pixels), with CRLF line ends to check exact bytes.
PGW = "0.5\r\n0.0\r\n0.0\r\n-0.5\r\n0.25\r\n99.75\r\n"


def _png(value: int) -> bytes:
    """A 4x4 greyscale PNG whose pixels are all ``value``."""
    buf = io.BytesIO()
    Image.fromarray(np.full((4, 4), value, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def _layers(d: Path, **values: int) -> Path:
    """``d/layers`` with one ``<name>.png`` + ``<name>.pgw`` per keyword."""
    root = d / "layers"
    root.mkdir(parents=True)
    for name, v in values.items():
        (root / f"{name.replace('_', '-')}.png").write_bytes(_png(v))
        (root / f"{name.replace('_', '-')}.pgw").write_bytes(PGW.encode())
    return root


def _rows(cat: Catalog) -> list[tuple[str, str]]:
    tbl = cat.query("SELECT region, name FROM region_layers ORDER BY region, name")
    return [(r["region"], r["name"]) for r in tbl.to_pylist()]


def test_round_trip_is_byte_identical(cat: Catalog, tmp_path: Path) -> None:
    """Stored layers export as files with exactly the ingested bytes, png then pgw by name."""
    src = _layers(tmp_path / "f", crosswalks=255, cycling_lanes=0)
    cat.cursor().execute("INSERT INTO regions VALUES ('demo', 8.68, 50.11)")
    assert store_flight_layers(cat, "demo", src) == 2
    out = export_region_layers(cat, "demo", tmp_path / "out")
    assert [p.name for p in out] == [
        "crosswalks.png",
        "crosswalks.pgw",
        "cycling-lanes.png",
        "cycling-lanes.pgw",
    ]
    for p in out:
        assert p.read_bytes() == (src / p.name).read_bytes()


def test_a_later_layer_of_the_same_name_replaces_it(cat: Catalog, tmp_path: Path) -> None:
    """A second store replaces the same-named layer and keeps the others."""
    cat.cursor().execute("INSERT INTO regions VALUES ('demo', 8.68, 50.11)")
    store_flight_layers(cat, "demo", _layers(tmp_path / "a", crosswalks=255, roads=10))
    store_flight_layers(cat, "demo", _layers(tmp_path / "b", crosswalks=7))
    layers = {layer.name: layer.png for layer in load_region_layers(cat, "demo")}
    assert layers == {"crosswalks": _png(7), "roads": _png(10)}


def test_ingest_stores_layers_once_per_region(tmp_path: Path, flight_dir: FlightDirMaker) -> None:
    """Ingesting a flight dir with layers/ twice keeps one row per layer, bytes unchanged."""
    d = flight_dir("f")
    _layers(d, crosswalks=255, parking_stalls=128)
    db = tmp_path / "p.duckdb"
    with Catalog.open(db) as cat:
        assert ingest_flight_dir(cat, d).status == "stored"
        assert ingest_flight_dir(cat, d).status == "already stored"
        assert _rows(cat) == [("demo", "crosswalks"), ("demo", "parking-stalls")]
        out = export_region_layers(cat, "demo", tmp_path / "out")
    assert all(p.read_bytes() == (d / "layers" / p.name).read_bytes() for p in out)


def test_ingest_without_layers_stores_none(tmp_path: Path, flight_dir: FlightDirMaker) -> None:
    """A flight dir without layers/ leaves the region with no layers (an empty export)."""
    with Catalog.open(tmp_path / "p.duckdb") as cat:
        ingest_flight_dir(cat, flight_dir("f"))
        assert load_region_layers(cat, "demo") == []
        assert export_region_layers(cat, "demo", tmp_path / "out") == []


@pytest.mark.parametrize(
    ("setup", "error", "match"),
    [
        (lambda r: (r / "roads.pgw").unlink(), ParamError, r"expected a world file roads\.pgw"),
        (lambda r: (r / "roads.png").unlink(), ParamError, r"expected roads\.png beside world"),
        (
            lambda r: (r / "roads.png").write_bytes(b"GIF89a"),
            ParamError,
            r"expected a PNG image at .*roads\.png",
        ),
        (
            lambda r: (r / "roads.pgw").write_text("1\n0\n0\n-1\n5\n"),
            RasterError,
            r"expected six numbers .* in world file .*roads\.pgw",
        ),
    ],
)
def test_bad_layers_are_refused_before_any_write(
    cat: Catalog, tmp_path: Path, setup: Callable[[Path], object], error: type, match: str
) -> None:
    """A PNG without its world file (or the reverse), a non-PNG, a bad world file: nothing kept."""
    cat.cursor().execute("INSERT INTO regions VALUES ('demo', 8.68, 50.11)")
    root = _layers(tmp_path / "f", roads=1, crosswalks=2)
    setup(root)
    with pytest.raises(error, match=match):
        store_flight_layers(cat, "demo", root)
    assert load_region_layers(cat, "demo") == []


def test_export_refuses_what_it_did_not_make(cat: Catalog, tmp_path: Path) -> None:
    """An existing layer file, or a file as the folder, is a ParamError; an unknown region too."""
    cat.cursor().execute("INSERT INTO regions VALUES ('demo', 8.68, 50.11)")
    store_flight_layers(cat, "demo", _layers(tmp_path / "f", roads=1))
    dest = tmp_path / "out"
    dest.mkdir()
    (dest / "roads.pgw").write_text("mine\n")
    with pytest.raises(ParamError, match=r"expected no layer files in .*out, got an existing"):
        export_region_layers(cat, "demo", dest)
    assert [p.name for p in dest.iterdir()] == ["roads.pgw"]
    assert (dest / "roads.pgw").read_text() == "mine\n"
    (tmp_path / "file").write_text("x")
    with pytest.raises(ParamError, match=r"expected a folder for the layers at .*file, got a file"):
        export_region_layers(cat, "demo", tmp_path / "file")
    with pytest.raises(NotFoundError, match=r"expected a region 'nope'"):
        export_region_layers(cat, "nope", tmp_path / "new")
    assert not (tmp_path / "new").exists()
