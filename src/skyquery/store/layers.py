"""World layers in the store: each region's georeferenced rasters, kept as files' bytes.

A flight directory may carry ``layers/<name>.png`` with its world file
``<name>.pgw`` (in region metres; the simulator writes ``roads``, ``crosswalks``,
``cycling-lanes`` and ``parking-stalls``). Ingest keeps them per region, so a
program's ``Import('crosswalks.png')`` finds the region's layer once the flight
directory is gone. Table, created on first use (``catalog.py``'s schema is left
alone)::

    region_layers   region, name, png BLOB, world_file VARCHAR, flight_id, updated_t
                    (one row per (region, name); a later flight's layer replaces it)

The bytes are kept exactly: :func:`export_region_layers` writes back files
identical to the ones ingested. Each world file is checked with
:func:`skyquery.geo.raster.read_world_file` before anything is stored.

Examples
--------
>>> with Catalog.open("project.duckdb") as cat:                 # doctest: +SKIP
...     store_flight_layers(cat, "demo", Path("flights/f001/layers"))
...     export_region_layers(cat, "demo", Path("layers_out"))
4
[PosixPath('layers_out/crosswalks.png'), PosixPath('layers_out/crosswalks.pgw'), ...]
"""

from __future__ import annotations

import contextlib
import os
import uuid
from dataclasses import dataclass
from pathlib import Path

import duckdb

from skyquery.errors import ParamError, RasterError
from skyquery.store.catalog import Catalog, now_t

__all__ = [
    "RegionLayer",
    "export_region_layers",
    "load_region_layers",
    "put_region_layers",
    "read_layers_dir",
    "store_flight_layers",
]

#: A layer's image and world-file suffixes, as the simulator writes them.
PNG_SUFFIX = ".png"
WORLD_FILE_SUFFIX = ".pgw"

_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_TABLE = (
    "CREATE TABLE IF NOT EXISTS region_layers ("
    "region VARCHAR NOT NULL, name VARCHAR NOT NULL, png BLOB NOT NULL, "
    "world_file VARCHAR NOT NULL, flight_id VARCHAR, updated_t DOUBLE NOT NULL, "
    "PRIMARY KEY (region, name))"
)


@dataclass(frozen=True)
class RegionLayer:
    """One layer: its name (the file stem), PNG bytes and world-file text."""

    name: str
    png: bytes
    world_file: str


def read_layers_dir(layers_dir: str | Path) -> list[RegionLayer]:
    """Read and check every ``<name>.png`` + ``<name>.pgw`` pair in ``layers_dir``, by name.

    Raises
    ------
    ParamError
        ``layers_dir`` is not a folder, a PNG has no world file or a world
        file no PNG, or a ``.png`` is not a PNG.
    RasterError
        A world file is not six numbers (from :func:`~skyquery.geo.raster.read_world_file`).
    """
    # Imported here: rasterio is only needed when a flight has layers.
    from skyquery.geo.raster import read_world_file

    root = Path(layers_dir)
    if not root.is_dir():
        raise ParamError(f"expected a folder of layers at {root}, got a missing path")
    files = {p.name: p for p in root.iterdir() if p.is_file()}
    pngs = sorted(p for p in files.values() if p.suffix.lower() == PNG_SUFFIX)
    stems = {p.stem for p in pngs}
    for p in files.values():
        if p.suffix.lower() == WORLD_FILE_SUFFIX and p.stem not in stems:
            raise ParamError(f"expected {p.stem}{PNG_SUFFIX} beside world file {p}, got none")
    layers = []
    for png in pngs:
        world = png.with_suffix(WORLD_FILE_SUFFIX)
        if not world.is_file():
            raise ParamError(f"expected a world file {world.name} beside layer {png}, got none")
        data = png.read_bytes()
        if not data.startswith(_PNG_MAGIC):
            raise ParamError(f"expected a PNG image at {png}, got other bytes")
        read_world_file(world)
        try:  # bytes, then decode: read_text would turn CRLF into LF
            text = world.read_bytes().decode("utf-8")
        except UnicodeDecodeError as e:  # read_world_file accepted it, so unlikely
            raise RasterError(f"expected a UTF-8 world file at {world}, got: {e}") from e
        layers.append(RegionLayer(png.stem, data, text))
    return layers


def put_region_layers(
    cur: duckdb.DuckDBPyConnection,
    region_id: str,
    layers: list[RegionLayer],
    flight_id: str | None = None,
) -> int:
    """Store ``layers`` for ``region_id`` on ``cur``, inside the caller's transaction.

    A layer with the name of a stored one replaces it; others are kept.
    Returns the number of layers written.
    """
    cur.execute(_TABLE)
    t = now_t()
    for layer in layers:
        cur.execute(
            "INSERT OR REPLACE INTO region_layers VALUES (?, ?, ?, ?, ?, ?)",
            [region_id, layer.name, layer.png, layer.world_file, flight_id, t],
        )
    return len(layers)


def store_flight_layers(
    cat: Catalog, region_id: str, layers_dir: Path, flight_id: str | None = None
) -> int:
    """Keep a flight directory's ``layers/`` for its region, in one transaction.

    Parameters
    ----------
    cat : Catalog
        A writable catalog.
    region_id : str
        The region's name.
    layers_dir : Path
        The ``layers/`` folder (see :func:`read_layers_dir` for what it must hold).
    flight_id : str, optional
        Recorded as where each layer came from.

    Returns
    -------
    int
        The number of layers stored.
    """
    layers = read_layers_dir(layers_dir)
    with cat.transaction() as cur:
        return put_region_layers(cur, region_id, layers, flight_id)


def load_region_layers(cat: Catalog, region_id: str) -> list[RegionLayer]:
    """The region's stored layers, by name (an empty list when it has none)."""
    if not _has_table(cat):
        return []
    tbl = cat.query(
        "SELECT name, png, world_file FROM region_layers WHERE region = ? ORDER BY name",
        [region_id],
    )
    return [
        RegionLayer(str(r["name"]), bytes(r["png"]), str(r["world_file"])) for r in tbl.to_pylist()
    ]


def export_region_layers(
    cat: Catalog, region_id: str, dest_dir: Path, *, overwrite: bool = False
) -> list[Path]:
    """Write the region's layers to ``dest_dir`` as ``<name>.png`` + ``<name>.pgw``.

    ``dest_dir`` is created when missing. Each file is written under a
    temporary name and renamed, so a failure leaves no half-written file.

    Returns
    -------
    list of Path
        The files written, ``png`` then ``pgw`` per layer, by name.

    Raises
    ------
    NotFoundError
        No region ``region_id`` in the store.
    ParamError
        ``dest_dir`` is a file, or a layer's file exists there (unless ``overwrite``).
    """
    cat.get_region(region_id)  # NotFoundError for an unknown region
    dest = Path(dest_dir)
    if dest.exists() and not dest.is_dir():
        raise ParamError(f"expected a folder for the layers at {dest}, got a file")
    layers = load_region_layers(cat, region_id)
    targets = [
        (dest / f"{layer.name}{suffix}", data)
        for layer in layers
        for suffix, data in (
            (PNG_SUFFIX, layer.png),
            (WORLD_FILE_SUFFIX, layer.world_file.encode("utf-8")),
        )
    ]
    if not overwrite:
        taken = [p for p, _ in targets if p.exists()]
        if taken:
            raise ParamError(
                f"expected no layer files in {dest}, got an existing {taken[0].name} "
                "(pass overwrite=True to replace them)"
            )
    dest.mkdir(parents=True, exist_ok=True)
    for path, data in targets:
        _write_bytes_atomically(path, data)
    return [p for p, _ in targets]


def _has_table(cat: Catalog) -> bool:
    rows = cat.query("SELECT 1 FROM duckdb_tables() WHERE table_name = 'region_layers'")
    return rows.num_rows > 0


def _write_bytes_atomically(path: Path, data: bytes) -> None:
    tmp = path.parent / f".{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp"
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
