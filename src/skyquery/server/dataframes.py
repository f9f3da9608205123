"""The dataframes of program runs: the files ``skyquery run`` writes, served by page.

Each program's latest run lives in ``outputs/<program>/`` (``NAME.parquet``,
``NAME.geojson``, ``NAME.csv``: exactly what ``skyquery run --store --format
parquet,geojson,csv`` writes) and ``outputs/<program>.index.json`` says which dataframes it
holds, of which type, with how many rows, and which are priority matrices. The server reads
those files and nothing else, so what the API shows is what the run wrote. Parsed files are
cached by modification time: a new run replaces them and the cache follows.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
import uuid
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from skyquery.errors import NotFoundError, ParamError
from skyquery.server.names import check_name, child

#: The index beside each program's output folder.
INDEX_SUFFIX = ".index.json"
#: The most rows one page may hold.
MAX_PAGE_ROWS = 10_000
#: The most distinct times ``times`` lists.
MAX_TIMES = 1000
#: Parsed files kept in memory.
CACHE_FILES = 64
#: Seconds to wait for a file a run is replacing before it counts as missing.
RENAME_WAIT_S = 0.05

T = TypeVar("T")


class _FileCache:
    """Parsed files by (path, mtime, size): a replaced file is parsed again."""

    def __init__(self, size: int = CACHE_FILES) -> None:
        self._lock = threading.Lock()
        self._items: OrderedDict[tuple[str, int, int], Any] = OrderedDict()
        self._size = size

    def get(self, path: Path, parse: Callable[[Path], T]) -> T:
        try:
            st = path.stat()
        except FileNotFoundError:
            # A run replacing its files moves the old one out just before the new one in:
            # look once more after that instant before calling the file missing.
            time.sleep(RENAME_WAIT_S)
            try:
                st = path.stat()
            except FileNotFoundError:
                raise NotFoundError(f"expected the file {path.name} of a run, found none") from None
        key = (str(path), st.st_mtime_ns, st.st_size)
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        value = parse(path)
        with self._lock:
            self._items[key] = value
            while len(self._items) > self._size:
                self._items.popitem(last=False)
        return value


def _json_value(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, list):
        return [_json_value(x) for x in v]
    return v


def time_mask(tbl: pa.Table, t0: float | None, t1: float | None) -> pa.Array | None:
    """Rows in ``[t0, t1]``: by ``t`` (a null ``t``, a static matrix, always passes), or for
    Sequences by ``[start_t, end_t]`` overlapping it; None when no bound is given."""
    if t0 is None and t1 is None:
        return None
    lo = -math.inf if t0 is None else t0
    hi = math.inf if t1 is None else t1
    names = tbl.column_names
    if "t" in names:
        t = tbl["t"]
        return pc.fill_null(pc.and_(pc.greater_equal(t, lo), pc.less_equal(t, hi)), True)
    if "start_t" in names and "end_t" in names:
        return pc.and_(pc.less_equal(tbl["start_t"], hi), pc.greater_equal(tbl["end_t"], lo))
    return None


def _feature_in(props: dict[str, Any], lo: float, hi: float) -> bool:
    t = props.get("t")
    if "t" in props:
        return t is None or lo <= t <= hi
    s, e = props.get("start_t"), props.get("end_t")
    if s is not None and e is not None:
        return bool(s <= hi and e >= lo)
    return True


class Dataframes:
    """The runs' outputs under ``outputs/``."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)
        self._cache = _FileCache()
        self._attached: dict[str, Path] = {}

    # ----- the index ------------------------------------------------------------------
    def attach(self, program: str, folder: Path) -> None:
        """Serve ``program``'s outputs from ``folder`` (the demo's loop writes them there)
        instead of ``outputs/<program>/``; its index stays beside the others."""
        self._attached[check_name(program, "program")] = Path(folder).resolve()

    def attached(self, program: str) -> bool:
        """Whether ``program``'s outputs are served from an attached folder."""
        return program in self._attached

    def out_dir(self, program: str) -> Path:
        """The output folder of ``program``'s runs."""
        check_name(program, "program")
        if program in self._attached:
            return self._attached[program]
        return child(self.folder, program)

    def _index_path(self, program: str) -> Path:
        return child(self.folder, check_name(program, "program") + INDEX_SUFFIX)

    def write_index(self, program: str, frames: dict[str, dict[str, Any]]) -> None:
        """Record the dataframes of ``program``'s latest run (atomically)."""
        p = self._index_path(program)
        doc = {"program": program, "updated_t": time.time(), "dataframes": frames}
        tmp = p.with_name(f".{p.name}.{uuid.uuid4().hex[:8]}.tmp")
        try:
            tmp.write_text(json.dumps(doc), encoding="utf-8")
            os.replace(tmp, p)
        finally:
            tmp.unlink(missing_ok=True)

    def index(self, program: str) -> dict[str, Any]:
        """The index of ``program``'s latest run; NotFoundError before its first run."""
        p = self._index_path(program)
        if not p.is_file():
            raise NotFoundError(f"expected a run of program {program!r}, found none")
        return self._cache.get(p, lambda q: json.loads(q.read_text(encoding="utf-8")))

    def programs(self) -> list[str]:
        """The programs that have a run, by name."""
        return sorted(p.name[: -len(INDEX_SUFFIX)] for p in self.folder.glob(f"*{INDEX_SUFFIX}")
                      if not p.name.startswith("."))  # fmt: skip

    def entry(self, program: str, name: str) -> dict[str, Any]:
        """The index entry of one dataframe; NotFoundError when the run has no such name."""
        check_name(name, "dataframe")
        frames = self.index(program)["dataframes"]
        if name not in frames:
            raise NotFoundError(
                f"expected a dataframe {name!r} in the run of program {program!r}, found only "
                f"{', '.join(sorted(frames)) or 'none'}"
            )
        return frames[name]

    def file(self, program: str, name: str, suffix: str) -> Path:
        """The run's file of one dataframe (``.parquet``, ``.geojson``, ``.csv``)."""
        self.entry(program, name)
        return child(self.out_dir(program), f"{name}{suffix}")

    # ----- contents -------------------------------------------------------------------
    def table(self, program: str, name: str) -> pa.Table:
        """The dataframe as the run's Parquet file holds it."""
        return self._cache.get(self.file(program, name, ".parquet"), pq.read_table)

    def describe(self, program: str, name: str) -> dict[str, Any]:
        """``Dataframe`` in ``docs/api.md``."""
        e = self.entry(program, name)
        tbl = self.table(program, name)
        base = f"/api/dataframes/{program}/{name}"
        return {
            "program": program,
            "name": name,
            "type": e["type"],
            "rows": tbl.num_rows,
            "columns": [f.name for f in tbl.schema if not pa.types.is_binary(f.type)],
            "t_range": t_range(tbl),
            "priority": bool(e.get("priority", False)),
            "grid": _grid(tbl),
            "rows_url": f"{base}/rows",
            "geojson_url": f"{base}/geojson",
            "csv_url": f"{base}/csv",
            "updated_t": self.index(program)["updated_t"],
        }

    def list_all(self) -> list[dict[str, Any]]:
        """Every dataframe of every program's latest run."""
        out = []
        for prog in self.programs():
            for name in self.index(prog)["dataframes"]:
                out.append(self.describe(prog, name))
        return out

    def rows(
        self,
        program: str,
        name: str,
        offset: int = 0,
        limit: int = 100,
        t0: float | None = None,
        t1: float | None = None,
        columns: list[str] | None = None,
    ) -> dict[str, Any]:
        """One page of rows, optionally within ``[t0, t1]``: the named ``columns``, or by
        default every column but the binary and list ones (:func:`page_columns`)."""
        if offset < 0 or not 1 <= limit <= MAX_PAGE_ROWS:
            raise ParamError(
                f"expected offset >= 0 and limit in 1..{MAX_PAGE_ROWS}, got {offset} and {limit}"
            )
        tbl = self.table(program, name)
        keep = page_columns(tbl, columns)
        mask = time_mask(tbl, t0, t1)
        if mask is not None:
            tbl = tbl.filter(mask)
        page = tbl.select(keep).slice(offset, limit)
        rows = _json_rows(page)
        return {"ok": True, "offset": offset, "limit": limit, "total": tbl.num_rows,
                "columns": keep, "rows": rows}  # fmt: skip

    def geojson(
        self, program: str, name: str, t0: float | None = None, t1: float | None = None
    ) -> dict[str, Any]:
        """The run's GeoJSON of one dataframe, optionally within ``[t0, t1]``."""
        doc = self._cache.get(
            self.file(program, name, ".geojson"),
            lambda p: json.loads(p.read_text(encoding="utf-8")),
        )
        if t0 is None and t1 is None:
            return doc
        lo = -math.inf if t0 is None else t0
        hi = math.inf if t1 is None else t1
        feats = [f for f in doc["features"] if _feature_in(f.get("properties") or {}, lo, hi)]
        return {**doc, "features": feats}

    def times(self, program: str, name: str) -> dict[str, Any]:
        """The distinct times of the rows (at most :data:`MAX_TIMES`, evenly picked)."""
        tbl = self.table(program, name)
        col = (
            "t" if "t" in tbl.column_names else "start_t" if "start_t" in tbl.column_names else None
        )
        ts: list[float] = []
        if col is not None:
            arr = np.asarray(pc.drop_null(tbl[col]).to_numpy(), dtype=np.float64)
            u = np.unique(arr[np.isfinite(arr)])
            if len(u) > MAX_TIMES:
                u = u[np.linspace(0, len(u) - 1, MAX_TIMES).round().astype(int)]
            ts = u.tolist()
        return {"ok": True, "t_range": t_range(tbl), "times": ts}


def page_columns(tbl: pa.Table, columns: list[str] | None) -> list[str]:
    """The columns of a page: those named (binary ones refused), or by default the scalar
    ones. A Sequences' ``detection_ids`` and ``path_m`` lists are left out by default: a
    page of long tracks would be megabytes, and the GeoJSON has the paths."""
    names = tbl.column_names
    if not columns:
        return [f.name for f in tbl.schema if not _nested_or_binary(f.type)]
    bad = [c for c in columns if c not in names or pa.types.is_binary(tbl.schema.field(c).type)]
    if bad:
        usable = [f.name for f in tbl.schema if not pa.types.is_binary(f.type)]
        raise ParamError(f"expected columns among {', '.join(usable)}, got {bad[0]!r}")
    return list(dict.fromkeys(columns))


def _nested_or_binary(t: pa.DataType) -> bool:
    return bool(pa.types.is_binary(t) or pa.types.is_list(t) or pa.types.is_large_list(t)
                or pa.types.is_fixed_size_list(t) or pa.types.is_struct(t))  # fmt: skip


def _json_rows(page: pa.Table) -> list[dict[str, Any]]:
    """Rows as JSON-ready dicts: NaN and infinities become None (JSON has neither)."""
    cols: dict[str, list[Any]] = {}
    for name in page.column_names:
        col = page[name]
        if pa.types.is_floating(col.type):
            arr = col.to_numpy(zero_copy_only=False).astype(np.float64)
            vals: list[Any] = arr.tolist()
            if not np.isfinite(arr).all():
                vals = [v if math.isfinite(v) else None for v in vals]
        elif pa.types.is_list(col.type) or pa.types.is_large_list(col.type):
            vals = [_json_value(v) for v in col.to_pylist()]
        else:
            vals = col.to_pylist()
        cols[name] = vals
    return [dict(zip(cols, row, strict=True)) for row in zip(*cols.values(), strict=True)]


def t_range(tbl: pa.Table) -> list[float] | None:
    """``[first, last]`` time of a table's rows (``t``, or ``start_t``..``end_t``), or None."""
    names = tbl.column_names
    lo_col, hi_col = ("t", "t") if "t" in names else ("start_t", "end_t")
    if lo_col not in names or hi_col not in names or tbl.num_rows == 0:
        return None
    lo = pc.min(tbl[lo_col]).as_py()
    hi = pc.max(tbl[hi_col]).as_py()
    if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
        return None
    return [float(lo), float(hi)]


def _grid(tbl: pa.Table) -> dict[str, Any] | None:
    meta = tbl.schema.metadata or {}
    raw = meta.get(b"grid")
    return None if raw is None else json.loads(raw)
