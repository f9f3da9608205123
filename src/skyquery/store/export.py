"""Export catalog rows as GeoJSON (RFC 7946), GeoParquet 1.0 or CSV, in WGS84 lon/lat.

Inside the store, frame footprints and detection boxes are in each region's
local metres; they are converted to lon/lat here, at the edge, with the
region's pyproj frame. Telemetry points use the stored lon/lat as they are.

* **telemetry**: one Point per sample (or, with ``track=True``, one LineString per flight).
* **frames**: one Polygon per frame footprint (frames without one get a null geometry).
* **detections**: the detection polygon when stored, else its axis-aligned world box.

Examples
--------
>>> with Catalog.open("skyquery.duckdb") as cat:                     # doctest: +SKIP
...     export_table(cat, "frames", "frames.geojson", "geojson", flight_id="f001")
300
"""

from __future__ import annotations

import contextlib
import json
import os
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import shapely
from pyproj import CRS

from skyquery.errors import ParamError, StoreError
from skyquery.store.catalog import Catalog

#: The tables :func:`export_table` knows, and the formats it writes.
EXPORT_TABLES: tuple[str, ...] = ("telemetry", "frames", "detections")
EXPORT_FORMATS: tuple[str, ...] = ("geojson", "geoparquet", "csv")
GEOPARQUET_VERSION = "1.0.0"

_BINARY_COLUMNS = ("footprint_wkb", "polygon_wkb")


@dataclass(frozen=True)
class GeoRows:
    """Rows ready to export: property columns plus one WGS84 geometry per row.

    Parameters
    ----------
    properties : pyarrow.Table
        The non-geometry columns.
    geometry : array of shapely geometries (or None)
        Lon/lat degrees, one per row; polygons wound counter-clockwise.
    """

    properties: pa.Table
    geometry: npt.NDArray[Any]

    def __post_init__(self) -> None:
        if len(self.geometry) != self.properties.num_rows:
            raise ParamError(
                f"GeoRows needs one geometry per row, got {len(self.geometry)} for "
                f"{self.properties.num_rows} rows"
            )

    def __len__(self) -> int:
        return int(self.properties.num_rows)

    def to_geojson(self, path: str | Path | None = None) -> dict[str, Any]:
        """The rows as an RFC 7946 FeatureCollection; written to ``path`` when given."""
        geoms = shapely.to_geojson(self.geometry)
        props = _json_safe(self.properties).to_pylist()
        features = [
            {
                "type": "Feature",
                "geometry": None if g is None else json.loads(g),
                "properties": p,
            }
            for g, p in zip(geoms, props, strict=True)
        ]
        fc: dict[str, Any] = {"type": "FeatureCollection", "features": features}
        if path is not None:
            Path(path).write_text(json.dumps(fc, allow_nan=False), encoding="utf-8")
        return fc

    def to_geoparquet(self, path: str | Path) -> None:
        """Write GeoParquet 1.0: a WKB ``geometry`` column and the ``geo`` schema metadata."""
        wkb = pa.array(shapely.to_wkb(self.geometry), pa.binary())
        tbl = self.properties.append_column("geometry", wkb)
        meta = dict(tbl.schema.metadata or {})
        meta[b"geo"] = json.dumps(self.geo_metadata()).encode()
        pq.write_table(tbl.replace_schema_metadata(meta), str(path))

    def geo_metadata(self) -> dict[str, Any]:
        """The GeoParquet 1.0 ``geo`` metadata for these rows."""
        present = self.geometry[~shapely.is_missing(self.geometry)]
        names = sorted({_GEOM_TYPE_NAMES[int(t)] for t in shapely.get_type_id(present)})
        col: dict[str, Any] = {
            "encoding": "WKB",
            "geometry_types": names,
            "crs": CRS.from_user_input("OGC:CRS84").to_json_dict(),
            "edges": "planar",
        }
        if len(present):
            b = shapely.total_bounds(present)
            col["bbox"] = [float(v) for v in b]
        if "Polygon" in names or "MultiPolygon" in names:
            col["orientation"] = "counterclockwise"
        return {
            "version": GEOPARQUET_VERSION,
            "primary_column": "geometry",
            "columns": {"geometry": col},
        }

    def to_csv(self, path: str | Path) -> None:
        """Write CSV: properties (list columns spread over ``name_0 ...``), ``geometry_wkt``."""
        cols: dict[str, pa.Array | pa.ChunkedArray] = {}
        for name in self.properties.column_names:
            c = self.properties[name].combine_chunks()
            if pa.types.is_fixed_size_list(c.type):
                width = c.type.list_size
                flat = np.asarray(c.flatten().to_numpy(zero_copy_only=False), dtype=np.float64)
                full = np.full((len(c), width), np.nan)
                valid = np.asarray(c.is_valid().to_numpy(zero_copy_only=False), dtype=bool)
                full[valid] = flat.reshape(-1, width)
                for k in range(width):
                    cols[f"{name}_{k}"] = pa.array(full[:, k])
            else:
                cols[name] = c
        cols["geometry_wkt"] = pa.array(
            shapely.to_wkt(self.geometry, rounding_precision=-1), pa.string()
        )
        pacsv.write_csv(pa.table(cols), str(path))


def export_table(
    cat: Catalog,
    table: str,
    path: str | Path,
    fmt: str,
    flight_id: str | None = None,
    *,
    track: bool = False,
    overwrite: bool = False,
) -> int:
    """Write one table (all flights, or one) to ``path`` in ``fmt``; returns the row count.

    Every check runs before anything is written. The file is written under a
    temporary name beside ``path`` and renamed into place, so a failed export
    leaves no half-written file; missing parent folders are created, and
    removed again when the export fails.

    Parameters
    ----------
    table : {"telemetry", "frames", "detections"}
    path : str or path
        The file to write: not a folder, and not an existing file unless ``overwrite``.
    fmt : {"geojson", "geoparquet", "csv"}
    track : bool
        For telemetry: one LineString per flight instead of one Point per sample.
    overwrite : bool
        Replace an existing file at ``path``.

    Raises
    ------
    ParamError
        An unknown table or format, or a ``path`` that is a folder, an
        existing file (without ``overwrite``) or below a file.
    NotFoundError
        ``flight_id`` is not in the store.
    """
    if fmt not in EXPORT_FORMATS:
        raise ParamError(f"export format must be one of {', '.join(EXPORT_FORMATS)}, got {fmt!r}")
    if table not in EXPORT_TABLES:
        raise ParamError(f"export table must be one of {', '.join(EXPORT_TABLES)}, got {table!r}")
    out = check_out_file(path, overwrite=overwrite)
    rows = export_rows(cat, table, flight_id, track=track)
    writers = {"geojson": rows.to_geojson, "geoparquet": rows.to_geoparquet, "csv": rows.to_csv}
    _write_atomically(out, writers[fmt])
    return len(rows)


def check_out_file(path: str | Path, *, overwrite: bool = False) -> Path:
    """Check that ``path`` can take a new output file, without writing anything.

    Raises
    ------
    ParamError
        ``path`` is a folder, an existing file (unless ``overwrite``), or lies
        below an existing file.
    """
    out = Path(path)
    if out.is_dir():
        raise ParamError(f"expected --out to name a file, got the folder {out}")
    if out.exists() and not overwrite:
        raise ParamError(
            f"expected --out to name a new file, got the existing file {out} "
            "(give --overwrite to replace it)"
        )
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ParamError(
                    f"expected --out inside a folder, got {out}, whose {parent} is a file"
                )
            break
    return out


def _write_atomically(out: Path, write: Callable[[Path], object]) -> None:
    """``write`` to a temporary file beside ``out``, then rename; undo everything on failure."""
    created = [p for p in reversed(out.parents) if not p.exists()]
    out.parent.mkdir(parents=True, exist_ok=True)
    # A fresh name rather than mkstemp, so the file gets the usual permissions, not 0600.
    tmp = out.parent / f".{out.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp"
    try:
        write(tmp)
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        for d in reversed(created):  # only the folders this export made
            with contextlib.suppress(OSError):
                d.rmdir()
        raise


def export_rows(
    cat: Catalog, table: str, flight_id: str | None = None, *, track: bool = False
) -> GeoRows:
    """The :class:`GeoRows` of one table (see the module docstring for the geometries)."""
    if table not in EXPORT_TABLES:
        raise ParamError(f"export table must be one of {', '.join(EXPORT_TABLES)}, got {table!r}")
    if flight_id is not None:
        cat.get_flight_record(flight_id)  # NotFoundError for an unknown flight
    if table == "telemetry":
        return telemetry_track_rows(cat, flight_id) if track else telemetry_rows(cat, flight_id)
    if table == "frames":
        return frames_rows(cat, flight_id)
    return detections_rows(cat, flight_id)


def telemetry_rows(cat: Catalog, flight_id: str | None = None) -> GeoRows:
    """One Point (the stored lon/lat) per telemetry sample."""
    tbl = cat.table("telemetry", flight_id)
    lon = _f64(tbl["lon"])
    lat = _f64(tbl["lat"])
    return GeoRows(tbl, np.asarray(shapely.points(lon, lat), dtype=object))


def telemetry_track_rows(cat: Catalog, flight_id: str | None = None) -> GeoRows:
    """One LineString per flight through its telemetry samples, in time order."""
    tbl = cat.table("telemetry", flight_id)
    fid = np.asarray(tbl["flight_id"].to_pylist(), dtype=object)
    ids, first, inverse, counts = np.unique(
        fid.astype(str), return_index=True, return_inverse=True, return_counts=True
    )
    if np.any(counts < 2):
        short = ids[counts < 2][0]
        raise StoreError(f"flight {short!r} has fewer than 2 telemetry samples, so no track")
    coords = np.column_stack([_f64(tbl["lon"]), _f64(tbl["lat"])])
    lines = shapely.linestrings(coords, indices=inverse) if len(coords) else np.zeros(0, object)
    t = _f64(tbl["t"])
    last = first + counts - 1
    props = pa.table(
        {
            "flight_id": pa.array(ids.tolist(), pa.string()),
            "start_t": t[first],
            "end_t": t[last],
            "samples": counts.astype(np.int64),
        }
    )
    return GeoRows(props, np.asarray(lines, dtype=object))


def frames_rows(cat: Catalog, flight_id: str | None = None) -> GeoRows:
    """One footprint Polygon per frame, in lon/lat."""
    tbl = cat.table("frames", flight_id)
    geoms = shapely.from_wkb(np.asarray(tbl["footprint_wkb"].to_pylist(), dtype=object))
    return _localised(cat, tbl, np.asarray(geoms, dtype=object))


def detections_rows(cat: Catalog, flight_id: str | None = None) -> GeoRows:
    """One Polygon per detection (its stored polygon, else its world box), in lon/lat."""
    tbl = cat.table("detections", flight_id)
    poly = shapely.from_wkb(np.asarray(tbl["polygon_wkb"].to_pylist(), dtype=object))
    box = shapely.box(
        _f64(tbl["xmin_m"]), _f64(tbl["ymin_m"]), _f64(tbl["xmax_m"]), _f64(tbl["ymax_m"])
    )
    geoms = np.where(shapely.is_missing(poly), box, poly)
    return _localised(cat, tbl, np.asarray(geoms, dtype=object))


# ----- internals ------------------------------------------------------------------------

_GEOM_TYPE_NAMES = {
    0: "Point",
    1: "LineString",
    2: "LinearRing",
    3: "Polygon",
    4: "MultiPoint",
    5: "MultiLineString",
    6: "MultiPolygon",
    7: "GeometryCollection",
}


def _localised(cat: Catalog, tbl: pa.Table, geoms_m: npt.NDArray[Any]) -> GeoRows:
    """Convert region-metre geometries to lon/lat, one region (flight) at a time."""
    out = np.empty(len(geoms_m), dtype=object)
    fid = np.asarray(tbl["flight_id"].to_pylist(), dtype=object).astype(str)
    for flight in np.unique(fid):
        sel = fid == flight
        region = cat.get_flight(str(flight)).region

        def to_lonlat(xy: npt.NDArray[np.float64], region: Any = region) -> Any:
            lon, lat = region.to_lonlat(xy[:, 0], xy[:, 1])
            return np.column_stack([lon, lat])

        out[sel] = shapely.transform(geoms_m[sel], to_lonlat)
    out = np.asarray(shapely.orient_polygons(out, exterior_cw=False), dtype=object)
    props = tbl.drop_columns([c for c in _BINARY_COLUMNS if c in tbl.column_names])
    return GeoRows(props, out)


def _f64(col: pa.ChunkedArray) -> npt.NDArray[np.float64]:
    return np.asarray(col.combine_chunks().fill_null(np.nan).to_numpy(), dtype=np.float64)


def _json_safe(tbl: pa.Table) -> pa.Table:
    """NaN floats become nulls (JSON has no NaN)."""
    cols = []
    for name in tbl.column_names:
        c = tbl[name]
        if pa.types.is_floating(c.type):
            c = pc.if_else(pc.is_nan(c), pa.scalar(None, c.type), c)
        cols.append(c)
    return pa.table(cols, names=tbl.column_names)
