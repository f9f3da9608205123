"""The catalog: one DuckDB file per project holding regions, flights and their rows.

Tables (see DESIGN.md "Core tables"):

``regions``      name, anchor_lon, anchor_lat
``flights``      id, drone, region, start_t, flight_json (the flight.json content), content_hash,
                 status, created_t, and the media's metadata (kind, path, fps, frame_count,
                 duration_s, width_px, height_px) and the telemetry file's path
``telemetry``    flight_id, t, lon, lat, alt_m, yaw_deg, x_m, y_m, yaw_rad (x/y in the region frame)
``telemetry_extra``  flight_id, name, values: one row per extra telemetry column (a DOUBLE[] list)
``frames``       flight_id, frame_idx, t, x_m, y_m, h_m, yaw_rad, H_img_to_world DOUBLE[9]
                 (row-major), footprint_wkb (region metres), align_quality, align_reason, method
``detections``   id, flight_id, frame_idx, t, cls, score, xmin_m, ymin_m, xmax_m, ymax_m,
                 polygon_wkb (optional, region metres), xmin_px, ymin_px, xmax_px, ymax_px, model

Rows go in and come out as columns (frames as a typed
:class:`~skyquery.align.frames_table.FramesTable`, other rows as a dict of NumPy arrays or
a ``pyarrow.Table``), handed to DuckDB through Arrow, never row by row. Reads run on their
own DuckDB cursor with no Python lock: DuckDB's MVCC gives each one a consistent snapshot.
Times are float seconds since the Unix epoch (``created_t`` too).
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, TypeAlias

import duckdb
import numpy as np
import numpy.typing as npt
import pyarrow as pa
import shapely

from skyquery.align.frames_table import FramesTable
from skyquery.errors import NotFoundError, StoreError
from skyquery.flight.model import Flight, Telemetry
from skyquery.geo.crs import Region

SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key VARCHAR PRIMARY KEY, value VARCHAR NOT NULL);
CREATE TABLE IF NOT EXISTS regions (
    name VARCHAR PRIMARY KEY, anchor_lon DOUBLE NOT NULL, anchor_lat DOUBLE NOT NULL);
CREATE TABLE IF NOT EXISTS flights (
    id VARCHAR PRIMARY KEY, drone VARCHAR NOT NULL, region VARCHAR NOT NULL,
    start_t DOUBLE NOT NULL, flight_json JSON NOT NULL, content_hash VARCHAR NOT NULL,
    status VARCHAR NOT NULL, created_t DOUBLE NOT NULL,
    media_kind VARCHAR, media_path VARCHAR, fps DOUBLE, frame_count BIGINT,
    duration_s DOUBLE, width_px INTEGER, height_px INTEGER, telemetry_path VARCHAR);
CREATE TABLE IF NOT EXISTS telemetry (
    flight_id VARCHAR NOT NULL, t DOUBLE NOT NULL, lon DOUBLE NOT NULL, lat DOUBLE NOT NULL,
    alt_m DOUBLE NOT NULL, yaw_deg DOUBLE, x_m DOUBLE NOT NULL, y_m DOUBLE NOT NULL,
    yaw_rad DOUBLE);
CREATE TABLE IF NOT EXISTS telemetry_extra (
    flight_id VARCHAR NOT NULL, name VARCHAR NOT NULL, "values" DOUBLE[] NOT NULL);
CREATE TABLE IF NOT EXISTS frames (
    flight_id VARCHAR NOT NULL, frame_idx BIGINT NOT NULL, t DOUBLE NOT NULL,
    x_m DOUBLE, y_m DOUBLE, h_m DOUBLE, yaw_rad DOUBLE, H_img_to_world DOUBLE[9],
    footprint_wkb BLOB, align_quality DOUBLE, align_reason VARCHAR, method VARCHAR);
CREATE SEQUENCE IF NOT EXISTS detection_id_seq START 1;
CREATE TABLE IF NOT EXISTS detections (
    id BIGINT NOT NULL, flight_id VARCHAR NOT NULL, frame_idx BIGINT NOT NULL,
    t DOUBLE NOT NULL, cls VARCHAR NOT NULL, score DOUBLE NOT NULL,
    xmin_m DOUBLE NOT NULL, ymin_m DOUBLE NOT NULL, xmax_m DOUBLE NOT NULL,
    ymax_m DOUBLE NOT NULL, polygon_wkb BLOB, xmin_px DOUBLE, ymin_px DOUBLE,
    xmax_px DOUBLE, ymax_px DOUBLE, model VARCHAR);
"""

#: Row tables keyed by flight, in the order a flight's rows are deleted.
ROW_TABLES: tuple[str, ...] = ("detections", "frames", "telemetry_extra", "telemetry")

# (column, Arrow type, required) for the columnar inputs of put_frames / put_detections
# (the frames columns are FramesTable's, with the footprint as WKB).
_FRAME_COLUMNS: tuple[tuple[str, pa.DataType, bool], ...] = (
    ("frame_idx", pa.int64(), True),
    ("t", pa.float64(), True),
    ("x_m", pa.float64(), False),
    ("y_m", pa.float64(), False),
    ("h_m", pa.float64(), False),
    ("yaw_rad", pa.float64(), False),
    ("H_img_to_world", pa.list_(pa.float64(), 9), False),
    ("footprint_wkb", pa.binary(), False),
    ("align_quality", pa.float64(), False),
    ("align_reason", pa.string(), False),
    ("method", pa.string(), False),
)
_DETECTION_COLUMNS: tuple[tuple[str, pa.DataType, bool], ...] = (
    ("frame_idx", pa.int64(), True),
    ("t", pa.float64(), True),
    ("cls", pa.string(), True),
    ("score", pa.float64(), True),
    ("xmin_m", pa.float64(), True),
    ("ymin_m", pa.float64(), True),
    ("xmax_m", pa.float64(), True),
    ("ymax_m", pa.float64(), True),
    ("polygon_wkb", pa.binary(), False),
    ("xmin_px", pa.float64(), False),
    ("ymin_px", pa.float64(), False),
    ("xmax_px", pa.float64(), False),
    ("ymax_px", pa.float64(), False),
    ("model", pa.string(), False),
)

#: Columnar input: a dict of arrays, or an Arrow table.
Columns: TypeAlias = Mapping[str, Any] | pa.Table


@dataclass(frozen=True)
class FlightRecord:
    """One row of the ``flights`` table, as :meth:`Catalog.list_flights` returns it."""

    id: str
    drone: str
    region: str
    start_t: float
    content_hash: str
    status: str
    created_t: float
    media_kind: str | None
    media_path: str | None
    fps: float | None
    frame_count: int | None
    duration_s: float | None
    width_px: int | None
    height_px: int | None
    telemetry_path: str | None


@dataclass(frozen=True)
class MediaInfo:
    """What the catalog keeps about a flight's video or image folder."""

    kind: str
    path: str
    fps: float
    frame_count: int
    duration_s: float
    width_px: int
    height_px: int


class Catalog:
    """A project's DuckDB catalog.

    Open one with :meth:`open`; it is a context manager.

    Examples
    --------
    >>> with Catalog.open(":memory:") as cat:
    ...     cat.list_flights()
    []
    """

    def __init__(self, con: duckdb.DuckDBPyConnection, path: str) -> None:
        self._con = con
        self.path = path

    # ----- lifecycle ------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | Path = ":memory:", *, read_only: bool = False) -> Catalog:
        """Open (creating when needed) the catalog at ``path``; ``":memory:"`` for a scratch one.

        Raises
        ------
        StoreError
            The file is not a DuckDB database, is locked by another process, or
            was written by a newer schema.
        """
        p = str(path)
        check_store_path(p, must_exist=read_only)
        if p != ":memory:" and not read_only:
            Path(p).parent.mkdir(parents=True, exist_ok=True)
        try:
            con = duckdb.connect(p, read_only=read_only)
        except duckdb.Error as e:
            raise StoreError(f"store {p} cannot be opened: {_first_line(e)}") from e
        cat = cls(con, p)
        if not read_only:
            cat._create_schema()
        cat._check_version()
        return cat

    def _create_schema(self) -> None:
        try:
            self._con.execute(_SCHEMA)
            self._con.execute(
                "INSERT INTO meta VALUES ('schema_version', ?) ON CONFLICT DO NOTHING",
                [str(SCHEMA_VERSION)],
            )
        except duckdb.Error as e:
            raise StoreError(f"store {self.path} cannot be initialised: {_first_line(e)}") from e

    def _check_version(self) -> None:
        try:
            row = first_row(self._con, "SELECT value FROM meta WHERE key = 'schema_version'")
        except duckdb.Error as e:
            raise StoreError(
                f"store {self.path}: expected a SkyQuery catalog, found no meta table"
            ) from e
        if row is None or int(row[0]) > SCHEMA_VERSION:
            raise StoreError(
                f"store {self.path}: expected schema version <= {SCHEMA_VERSION}, "
                f"found {None if row is None else row[0]}"
            )

    def close(self) -> None:
        """Close the connection."""
        self._con.close()

    def __enter__(self) -> Catalog:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # ----- transactions ---------------------------------------------------------------
    def cursor(self) -> duckdb.DuckDBPyConnection:
        """A new DuckDB cursor on this catalog (its own transactions; safe per thread)."""
        return self._con.cursor()

    @contextmanager
    def transaction(
        self, outer: duckdb.DuckDBPyConnection | None = None
    ) -> Iterator[duckdb.DuckDBPyConnection]:
        """A cursor inside ``BEGIN ... COMMIT``; any exception rolls everything back.

        With ``outer`` (a cursor of an open transaction) it is that cursor, and the writes
        commit with the caller's: a writer that takes a ``cur`` argument uses this, so that
        several writes (frames, groups, a stage mark) commit as one.
        """
        if outer is not None:
            yield outer
            return
        cur = self._con.cursor()
        cur.execute("BEGIN TRANSACTION")
        try:
            yield cur
        except BaseException:
            cur.execute("ROLLBACK")
            cur.close()
            raise
        try:
            cur.execute("COMMIT")
        except duckdb.Error as e:
            raise StoreError(f"store {self.path}: commit failed: {_first_line(e)}") from e
        finally:
            cur.close()

    def query(self, sql: str, params: list[Any] | None = None) -> pa.Table:
        """Run a read query on its own cursor and return the result as Arrow."""
        cur = self._con.cursor()
        try:
            return (cur.sql(sql, params=params) if params else cur.sql(sql)).to_arrow_table()
        finally:
            cur.close()

    # ----- regions and flights ----------------------------------------------------------
    def get_region(self, name: str) -> Region:
        """The region called ``name``; :class:`NotFoundError` when there is none."""
        rows = self.query("SELECT anchor_lon, anchor_lat FROM regions WHERE name = ?", [name])
        if rows.num_rows == 0:
            raise NotFoundError(f"expected a region {name!r} in store {self.path}, found none")
        return Region(name, rows["anchor_lon"][0].as_py(), rows["anchor_lat"][0].as_py())

    def list_regions(self) -> list[Region]:
        """Every region, by name."""
        rows = self.query("SELECT name, anchor_lon, anchor_lat FROM regions ORDER BY name")
        return [Region(**r) for r in rows.to_pylist()]

    def list_flights(self, *, include_incomplete: bool = False) -> list[FlightRecord]:
        """The stored flights ordered by start time (complete ones unless asked otherwise)."""
        cols = ", ".join(FlightRecord.__dataclass_fields__)
        where = "" if include_incomplete else "WHERE status = 'complete'"
        rows = self.query(f"SELECT {cols} FROM flights {where} ORDER BY start_t, id")
        return [FlightRecord(**r) for r in rows.to_pylist()]

    def has_flight(self, flight_id: str) -> bool:
        """True when a complete flight ``flight_id`` is stored."""
        rows = self.query("SELECT 1 FROM flights WHERE id = ? AND status = 'complete'", [flight_id])
        return rows.num_rows > 0

    def get_flight_record(self, flight_id: str) -> FlightRecord:
        """The ``flights`` row of a complete flight."""
        cols = ", ".join(FlightRecord.__dataclass_fields__)
        rows = self.query(
            f"SELECT {cols} FROM flights WHERE id = ? AND status = 'complete'", [flight_id]
        )
        if rows.num_rows == 0:
            raise NotFoundError(f"expected a flight {flight_id!r} in store {self.path}, found none")
        return FlightRecord(**rows.to_pylist()[0])

    def get_flight(self, flight_id: str) -> Flight:
        """The :class:`Flight` as it was ingested (from the stored flight.json content)."""
        rows = self.query(
            "SELECT flight_json FROM flights WHERE id = ? AND status = 'complete'", [flight_id]
        )
        if rows.num_rows == 0:
            raise NotFoundError(f"expected a flight {flight_id!r} in store {self.path}, found none")
        return Flight.from_dict(json.loads(rows["flight_json"][0].as_py()), source=self.path)

    def get_telemetry(self, flight_id: str) -> Telemetry:
        """The flight's telemetry as ingested (its own clock; lon/lat, alt_m, yaw_deg, extras)."""
        self._require_flight(flight_id)
        cur = self._con.cursor()
        try:
            cols = cur.sql(
                "SELECT t, lon, lat, alt_m, yaw_deg FROM telemetry WHERE flight_id = ? ORDER BY t",
                params=[flight_id],
            ).fetchnumpy()
            extra_rows = cur.execute(
                'SELECT name, "values" FROM telemetry_extra WHERE flight_id = ? ORDER BY name',
                [flight_id],
            ).fetchall()
        finally:
            cur.close()
        a = {k: _f64(v) for k, v in cols.items()}
        return Telemetry(
            t=a["t"],
            lon=a["lon"],
            lat=a["lat"],
            alt_m=a["alt_m"],
            yaw_deg=a["yaw_deg"],
            extra={str(n): np.asarray(v, dtype=np.float64) for n, v in extra_rows},
            source=f"{self.path}:{flight_id}",
            # Ingest marks a flight stored without any date in flight.json's extra.
            clock=str(self.get_flight(flight_id).extra.get("clock", "absolute")),
        )

    def get_telemetry_local(self, flight_id: str) -> dict[str, npt.NDArray[Any]]:
        """The flight's telemetry in the region frame: ``t, x_m, y_m, alt_m, yaw_rad``."""
        self._require_flight(flight_id)
        cur = self._con.cursor()
        try:
            cols = cur.sql(
                "SELECT t, x_m, y_m, alt_m, yaw_rad FROM telemetry WHERE flight_id = ? ORDER BY t",
                params=[flight_id],
            ).fetchnumpy()
        finally:
            cur.close()
        return {k: _f64(v) for k, v in cols.items()}

    def table(self, name: str, flight_id: str | None = None) -> pa.Table:
        """A whole row table (``telemetry``, ``frames``, ``detections``), or one flight's rows."""
        if name not in ("telemetry", "frames", "detections", "flights", "regions"):
            raise StoreError(
                f"expected a table telemetry, frames, detections, flights or regions, got {name!r}"
            )
        order = {
            "telemetry": "flight_id, t",
            "frames": "flight_id, frame_idx",
            "detections": "flight_id, frame_idx, id",
            "flights": "id",
            "regions": "name",
        }[name]
        if flight_id is None:
            return self.query(f"SELECT * FROM {name} ORDER BY {order}")
        key = {"flights": "id", "regions": "name"}.get(name, "flight_id")
        return self.query(f"SELECT * FROM {name} WHERE {key} = ? ORDER BY {order}", [flight_id])

    # ----- frames and detections ------------------------------------------------------------
    def put_frames(
        self,
        flight_id: str,
        frames: FramesTable,
        *,
        replace: bool = True,
        cur: duckdb.DuckDBPyConnection | None = None,
    ) -> int:
        """Store per-frame poses and footprints for a flight; returns the rows written.

        Parameters
        ----------
        flight_id : str
            A complete flight in the store.
        frames : FramesTable
            The aligned frames; its absent optional columns are stored as NULL.
        replace : bool
            Drop the flight's other frames first. Otherwise rows with the same
            ``frame_idx`` are replaced and the rest kept (segments processed apart).
        cur : cursor, optional
            Write inside the caller's transaction (:meth:`transaction`), so that the
            frames commit together with other writes; by default, in one of their own.
        """
        tbl = _to_arrow(
            frames.columns(), _FRAME_COLUMNS, "frames", geometry=("footprint", "footprint_wkb")
        )
        names = ", ".join(c for c, _, _ in _FRAME_COLUMNS)
        with self.transaction(cur) as cur:
            self._require_flight(flight_id, cur)
            cur.register("_frames_in", tbl)
            if replace:
                cur.execute("DELETE FROM frames WHERE flight_id = ?", [flight_id])
            else:
                cur.execute(
                    "DELETE FROM frames WHERE flight_id = ? "
                    "AND frame_idx IN (SELECT frame_idx FROM _frames_in)",
                    [flight_id],
                )
            cur.execute(
                f"INSERT INTO frames (flight_id, {names}) SELECT ?, {names} FROM _frames_in",
                [flight_id],
            )
            cur.unregister("_frames_in")
        return int(tbl.num_rows)

    def get_frames(self, flight_id: str) -> FramesTable:
        """A flight's frames, by ``frame_idx``.

        Every column is present: NULLs come back as NaN (numbers, ``H_img_to_world``)
        or ``None`` (footprints, reasons, methods).
        """
        self._require_flight(flight_id)
        tbl = self.table("frames", flight_id)
        out = _to_numpy(tbl)
        H = tbl["H_img_to_world"].combine_chunks()
        flat = np.asarray(H.flatten().to_numpy(zero_copy_only=False), dtype=np.float64)
        Hs = np.full((len(tbl), 9), np.nan)
        valid = np.asarray(H.is_valid().to_numpy(zero_copy_only=False), dtype=bool)
        Hs[valid] = flat.reshape(-1, 9)
        return FramesTable(
            frame_idx=out["frame_idx"],
            t=out["t"],
            x_m=out["x_m"],
            y_m=out["y_m"],
            h_m=out["h_m"],
            yaw_rad=out["yaw_rad"],
            H_img_to_world=Hs.reshape(-1, 3, 3),
            footprint=shapely.from_wkb(out["footprint_wkb"]),
            align_quality=out["align_quality"],
            align_reason=out["align_reason"],
            method=out["method"],
        )

    def put_detections(
        self,
        flight_id: str,
        detections: Columns,
        *,
        replace: bool = True,
        model: str | None = None,
        cur: duckdb.DuckDBPyConnection | None = None,
    ) -> npt.NDArray[np.int64]:
        """Store detections for a flight; returns the ids the store gave them.

        Parameters
        ----------
        flight_id : str
            A complete flight in the store.
        detections : dict of arrays or pyarrow.Table
            ``frame_idx, t, cls, score, xmin_m, ymin_m, xmax_m, ymax_m`` (required),
            and any of ``polygon`` (shapely) or ``polygon_wkb``, the pixel box
            ``xmin_px, ymin_px, xmax_px, ymax_px``, and ``model``.
        replace : bool
            Drop the flight's earlier detections first (else append).
        model : str, optional
            With ``replace``, drop only the earlier detections of this model (a detector
            rerun on a flight keeps the other models' rows).
        cur : cursor, optional
            Write inside the caller's transaction (:meth:`transaction`); by default, in
            one of their own.
        """
        tbl = _to_arrow(
            detections, _DETECTION_COLUMNS, "detections", geometry=("polygon", "polygon_wkb")
        )
        names = ", ".join(c for c, _, _ in _DETECTION_COLUMNS)
        with self.transaction(cur) as cur:
            self._require_flight(flight_id, cur)
            if replace and model is not None:
                cur.execute(
                    "DELETE FROM detections WHERE flight_id = ? AND model = ?", [flight_id, model]
                )
            elif replace:
                cur.execute("DELETE FROM detections WHERE flight_id = ?", [flight_id])
            n = tbl.num_rows
            if n:
                # One sequence draw per row, fetched together: the ids are unique across
                # concurrent writers, and the rows still go in as one Arrow insert.
                ids = cur.execute(
                    "SELECT nextval('detection_id_seq') AS id FROM range(?)", [n]
                ).fetchnumpy()["id"]
                ids = np.sort(np.asarray(ids, dtype=np.int64))
                tbl = tbl.add_column(0, "id", pa.array(ids, pa.int64()))
                cur.register("_det_in", tbl)
                cur.execute(
                    f"INSERT INTO detections (id, flight_id, {names}) "
                    f"SELECT id, ?, {names} FROM _det_in",
                    [flight_id],
                )
                cur.unregister("_det_in")
                return ids
        return np.zeros(0, dtype=np.int64)

    def get_detections(self, flight_id: str) -> dict[str, npt.NDArray[Any]]:
        """A flight's detections as columns (by frame, then id); ``polygon`` as shapely."""
        self._require_flight(flight_id)
        out = _to_numpy(self.table("detections", flight_id))
        out["polygon"] = shapely.from_wkb(out["polygon_wkb"])
        return out

    # ----- internals ------------------------------------------------------------------
    def _require_flight(self, flight_id: str, cur: duckdb.DuckDBPyConnection | None = None) -> None:
        c = cur or self._con.cursor()
        try:
            row = first_row(
                c, "SELECT 1 FROM flights WHERE id = ? AND status = 'complete'", [flight_id]
            )
        finally:
            if cur is None:
                c.close()
        if row is None:
            raise NotFoundError(f"expected a flight {flight_id!r} in store {self.path}, found none")


def check_store_path(path: str | Path, *, must_exist: bool = False) -> None:
    """Check, without touching anything, that ``path`` can be (or is) a store file.

    Raises
    ------
    StoreError
        ``path`` is a folder, lies below a file, or is missing when ``must_exist``.
    """
    p = str(path)
    if p == ":memory:":
        return
    file = Path(p)
    if file.is_dir():
        raise StoreError(f"expected a store file at {p}, got a folder")
    if must_exist and not file.is_file():
        raise StoreError(f"expected a store file at {p}, got a missing path")
    for parent in file.parents:
        if parent.exists():
            if not parent.is_dir():
                raise StoreError(
                    f"expected a store file at {p}, got a path below the file {parent}"
                )
            break


def first_row(cur: duckdb.DuckDBPyConnection, sql: str, params: list[Any] | None = None) -> Any:
    """The first row of a query, or None; the result is read to its end."""
    rows = cur.execute(sql, params or []).fetchall()
    return rows[0] if rows else None


def now_t() -> float:
    """The current Unix time in seconds (for ``created_t``)."""
    return time.time()


def _first_line(e: BaseException) -> str:
    s = str(e).strip().splitlines()
    return s[0] if s else type(e).__name__


def _f64(a: Any) -> npt.NDArray[np.float64]:
    arr = np.ma.filled(a, np.nan) if isinstance(a, np.ma.MaskedArray) else a
    return np.asarray(arr, dtype=np.float64)


def _to_numpy(tbl: pa.Table) -> dict[str, npt.NDArray[Any]]:
    out: dict[str, npt.NDArray[Any]] = {}
    for name in tbl.column_names:
        col = tbl[name].combine_chunks()
        if pa.types.is_floating(col.type):
            out[name] = np.asarray(col.fill_null(np.nan).to_numpy(), dtype=np.float64)
        elif pa.types.is_integer(col.type) and col.null_count == 0:
            out[name] = np.asarray(col.to_numpy(), dtype=np.int64)
        else:
            out[name] = np.asarray(col.to_pylist(), dtype=object)
    return out


def _to_arrow(
    cols: Columns,
    spec: tuple[tuple[str, pa.DataType, bool], ...],
    what: str,
    geometry: tuple[str, str],
) -> pa.Table:
    """Columns (dict or Arrow) to an Arrow table with exactly the ``spec`` columns, typed."""
    if isinstance(cols, pa.Table):
        src: dict[str, Any] = {n: cols[n] for n in cols.column_names}
    else:
        src = dict(cols)
    geom_name, wkb_name = geometry
    if geom_name in src:
        if wkb_name in src:
            raise StoreError(f"{what}: expected {geom_name!r} or {wkb_name!r}, got both")
        g = src.pop(geom_name)
        g = g.to_pylist() if isinstance(g, pa.ChunkedArray | pa.Array) else g
        src[wkb_name] = shapely.to_wkb(np.asarray(g, dtype=object))
    known = {c for c, _, _ in spec}
    unknown = sorted(set(src) - known - {"flight_id", "id"})
    if unknown:
        raise StoreError(f"{what}: expected columns among {sorted(known)}, got unknown {unknown}")
    lengths = {k: len(v) for k, v in src.items()}
    if len(set(lengths.values())) > 1:
        raise StoreError(f"{what}: expected columns of one length, got {lengths}")
    n = next(iter(lengths.values()), 0)
    arrays: list[pa.Array] = []
    for name, typ, required in spec:
        if name not in src:
            if required:
                raise StoreError(f"{what}: expected a {name!r} column, found none")
            arrays.append(pa.nulls(n, typ))
            continue
        arrays.append(_as_arrow_column(src[name], typ, name, what))
    return pa.Table.from_arrays(arrays, names=[c for c, _, _ in spec])


def _as_arrow_column(v: Any, typ: pa.DataType, name: str, what: str) -> pa.Array:
    if isinstance(v, pa.ChunkedArray):
        v = v.combine_chunks()
    try:
        if isinstance(v, pa.Array):
            return v.cast(typ)
        if pa.types.is_fixed_size_list(typ):
            a = np.asarray(v, dtype=np.float64).reshape(-1, 9)
            return pa.FixedSizeListArray.from_arrays(pa.array(a.ravel(), pa.float64()), 9)
        if pa.types.is_binary(typ) and isinstance(v, np.ndarray) and v.dtype == np.uint8:
            # (N, k) bytes, one fixed-size value per row (box polygons as WKB, built in
            # NumPy): straight from the buffer, no Python object per row.
            a = np.ascontiguousarray(v.reshape(len(v), -1))
            fixed = pa.FixedSizeBinaryArray.from_buffers(
                pa.binary(a.shape[1]), len(a), [None, pa.py_buffer(a.tobytes())]
            )
            return fixed.cast(typ)
        if pa.types.is_binary(typ) or pa.types.is_string(typ):
            return pa.array(np.asarray(v, dtype=object), typ)
        return pa.array(np.asarray(v), typ)
    except (
        pa.ArrowInvalid,
        pa.ArrowTypeError,
        pa.ArrowNotImplementedError,
        ValueError,
        TypeError,
    ) as e:
        raise StoreError(f"{what}: column {name!r} cannot be read as {typ}: {e}") from e


def media_info_from(info: Any, kind: str) -> MediaInfo:
    """A :class:`MediaInfo` from :class:`skyquery.flight.video.VideoInfo`."""
    return MediaInfo(
        kind=kind,
        path=str(Path(info.path).resolve()),
        fps=float(info.fps),
        frame_count=int(info.frame_count),
        duration_s=float(info.duration_s),
        width_px=int(info.width_px),
        height_px=int(info.height_px),
    )
