"""The engine's dataframe types: Detections, Sequences, Matrix (and frame Footprints).

Each is a dataclass of parallel NumPy columns plus an open ``extra`` dict of more columns of
the same length. They provide ``empty()``, ``concat([...])``, ``len()`` and mask or index
selection (``frame[mask]``), and never change in place: selection and concatenation return
new objects. Arrow (``to_arrow`` / ``from_arrow``), GeoJSON (``to_geojson``) and CSV
(``to_csv``) exporters live here too, so every operator output can be written.

Detections hold world boxes as axis-aligned bounds in region metres (``xmin_m`` ..
``ymax_m``, the store's columns); the centre is derived. Sequences reference a pool of
detections in CSR form: sequence ``k`` is ``detections[members[offsets[k]:offsets[k+1]]]``,
ordered by time. A Matrix is observations ``(i, j, t, value)`` on a grid: a cell observed with
no objects has a row with value 0; a cell never observed has no row. A *static* matrix (from
``Aggregate``, ``Thin``, ``Import``) has ``t = NaN`` and holds at all times.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import shapely

from skyquery.errors import ParamError
from skyquery.geo.crs import Region
from skyquery.geo.grid import Grid

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
StrArray = npt.NDArray[np.object_]
Selector = npt.ArrayLike | slice

_T = TypeVar("_T", bound="_Columns")

_KIND_DTYPE: dict[str, Any] = {"i": np.int64, "f": np.float64, "s": np.object_}


def _as_column(v: Any, kind: str, name: str, owner: str) -> npt.NDArray[Any]:
    a = np.asarray(v, dtype=_KIND_DTYPE[kind])
    if a.ndim != 1:
        raise ParamError(f"{owner}.{name} must be a 1-D column, got shape {a.shape}")
    return a


def exact_id(ids: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Int64 ids as two float columns that hold them exactly (high and low 31 bits)."""
    a = np.asarray(ids, dtype=np.int64)
    return np.column_stack([a >> 31, a & np.int64(2**31 - 1)]).astype(np.float64)


class _Columns:
    """Shared machinery: parallel columns named by ``_COLUMNS`` plus ``extra``."""

    extra: dict[str, npt.NDArray[Any]]

    #: (name, kind) with kind ``i`` int64, ``f`` float64, ``s`` str objects.
    _COLUMNS: ClassVar[tuple[tuple[str, str], ...]] = ()

    def _check_columns(self) -> None:
        owner = type(self).__name__
        n: int | None = None
        for name, kind in self._COLUMNS:
            a = _as_column(getattr(self, name), kind, name, owner)
            object.__setattr__(self, name, a)
            if n is None:
                n = len(a)
            elif len(a) != n:
                raise ParamError(
                    f"{owner} columns must have one length, got {n} rows and {len(a)} in {name!r}"
                )
        extra = self.extra
        fixed: dict[str, npt.NDArray[Any]] = {}
        for k, v in extra.items():
            a = np.asarray(v)
            if a.ndim < 1 or len(a) != (n or 0):
                raise ParamError(
                    f"{owner}.extra[{k!r}] must have {n} rows, got shape {np.shape(a)}"
                )
            fixed[k] = a
        object.__setattr__(self, "extra", fixed)

    def __len__(self) -> int:
        first = self._COLUMNS[0][0]
        return len(getattr(self, first))

    def _columns(self) -> dict[str, npt.NDArray[Any]]:
        return {name: getattr(self, name) for name, _ in self._COLUMNS}

    def _take(self: _T, sel: Selector) -> _T:
        """Rows ``sel`` (a boolean mask, integer indices or a slice) of every column."""
        if not isinstance(sel, slice):
            sel = np.asarray(sel)
            if sel.dtype == np.bool_ and sel.shape != (len(self),):
                raise ParamError(
                    f"a {type(self).__name__} mask must have shape ({len(self)},), got {sel.shape}"
                )
        cols = {k: v[sel] for k, v in self._columns().items()}
        extra = {k: v[sel] for k, v in self.extra.items()}
        out: _T = replace(self, **cols, extra=extra)  # type: ignore[type-var]
        return out


def _concat_columns(
    parts: Sequence[_Columns], names: Iterable[str]
) -> tuple[dict[str, Any], dict[str, Any]]:
    cols = {n: np.concatenate([getattr(p, n) for p in parts]) for n in names}
    keys = set.intersection(*(set(p.extra) for p in parts)) if parts else set()
    extra = {
        k: np.concatenate([p.extra[k] for p in parts])
        for k in sorted(keys, key=list(parts[0].extra).index)
    }
    return cols, extra


def _arrow_value(a: npt.NDArray[Any]) -> pa.Array:
    if a.dtype == np.object_:
        return pa.array([None if v is None else str(v) for v in a], type=pa.string())
    if a.ndim > 1:
        return pa.array(list(a))
    return pa.array(a)


def _from_arrow_value(col: pa.ChunkedArray | pa.Array) -> npt.NDArray[Any]:
    if pa.types.is_string(col.type) or pa.types.is_large_string(col.type):
        return np.asarray(col.to_pylist(), dtype=object)
    if pa.types.is_list(col.type) or pa.types.is_fixed_size_list(col.type):
        return np.asarray(col.to_pylist())
    return np.asarray(col.to_numpy(zero_copy_only=False))


def _write_csv(table: pa.Table, path: str | Path) -> None:
    """Write an Arrow table as CSV (lists as JSON text) with Python's csv module."""
    cols = [c.to_pylist() for c in table.columns]
    with open(path, "w", encoding="utf-8", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(table.column_names)
        for row in zip(*cols, strict=True):
            w.writerow([json.dumps(v) if isinstance(v, list) else v for v in row])


# ----------------------------------------------------------------------- detections


@dataclass(frozen=True, eq=False)
class Detections(_Columns):
    """Detected objects, one row each, with world boxes in region metres.

    Parameters
    ----------
    id : (N,) int64
        Unique detection id.
    flight_id : (N,) str
        The flight the frame belongs to.
    frame_idx : (N,) int64
        Frame index within the flight.
    t : (N,) float64
        Frame time, seconds since the Unix epoch.
    cls : (N,) str
        Object class (``car``, ``pedestrian``, ...).
    score : (N,) float64
        Detector confidence in ``[0, 1]``.
    xmin_m, ymin_m, xmax_m, ymax_m : (N,) float64
        Axis-aligned world box in the region frame.
    xmin_px, ymin_px, xmax_px, ymax_px : (N,) float64
        Pixel box in the frame (NaN when unknown).
    model : (N,) str
        The detection source (model name).
    extra : dict
        More columns of length N (e.g. ``object_id`` for ground truth, ``heading_rad``).

    Examples
    --------
    >>> d = Detections.from_columns(flight_id=["f", "f"], frame_idx=[0, 1], t=[0.0, 0.2],
    ...                             x_m=[1.0, 1.5], y_m=[2.0, 2.0], length_m=4.0, width_m=2.0)
    >>> len(d), d.x_m.tolist(), d.xmin_m.tolist()
    (2, [1.0, 1.5], [-1.0, -0.5])
    """

    id: IntArray
    flight_id: StrArray
    frame_idx: IntArray
    t: FloatArray
    cls: StrArray
    score: FloatArray
    xmin_m: FloatArray
    ymin_m: FloatArray
    xmax_m: FloatArray
    ymax_m: FloatArray
    xmin_px: FloatArray
    ymin_px: FloatArray
    xmax_px: FloatArray
    ymax_px: FloatArray
    model: StrArray
    extra: dict[str, npt.NDArray[Any]] = field(default_factory=dict)

    _COLUMNS: ClassVar[tuple[tuple[str, str], ...]] = (
        ("id", "i"),
        ("flight_id", "s"),
        ("frame_idx", "i"),
        ("t", "f"),
        ("cls", "s"),
        ("score", "f"),
        ("xmin_m", "f"),
        ("ymin_m", "f"),
        ("xmax_m", "f"),
        ("ymax_m", "f"),
        ("xmin_px", "f"),
        ("ymin_px", "f"),
        ("xmax_px", "f"),
        ("ymax_px", "f"),
        ("model", "s"),
    )

    def __post_init__(self) -> None:
        self._check_columns()

    @classmethod
    def from_columns(
        cls,
        *,
        flight_id: npt.ArrayLike,
        frame_idx: npt.ArrayLike,
        t: npt.ArrayLike,
        id: npt.ArrayLike | None = None,
        cls_: npt.ArrayLike | str = "car",
        score: npt.ArrayLike | float = 1.0,
        xmin_m: npt.ArrayLike | None = None,
        ymin_m: npt.ArrayLike | None = None,
        xmax_m: npt.ArrayLike | None = None,
        ymax_m: npt.ArrayLike | None = None,
        x_m: npt.ArrayLike | None = None,
        y_m: npt.ArrayLike | None = None,
        length_m: npt.ArrayLike | float | None = None,
        width_m: npt.ArrayLike | float | None = None,
        heading_rad: npt.ArrayLike | float = 0.0,
        xyxy_px: npt.ArrayLike | None = None,
        model: npt.ArrayLike | str = "",
        extra: Mapping[str, npt.ArrayLike] | None = None,
    ) -> Detections:
        """Build detections from bounds, or from centre, size and heading (rotated box).

        A box given as centre ``(x_m, y_m)``, ``length_m`` along ``heading_rad`` and
        ``width_m`` across it is stored as its axis-aligned bounds. Scalars broadcast. Ids
        default to ``0..N-1``.
        """
        t_a = np.asarray(t, dtype=np.float64)
        n = len(t_a)

        def full(v: Any, dtype: Any) -> npt.NDArray[Any]:
            a = np.asarray(v, dtype=dtype)
            return np.full(n, a.item(), dtype=dtype) if a.ndim == 0 else a

        if x_m is not None:
            if y_m is None or length_m is None or width_m is None:
                raise ParamError("a centre box needs x_m, y_m, length_m and width_m, got a part")
            x, y = full(x_m, np.float64), full(y_m, np.float64)
            h = full(heading_rad, np.float64)
            ln, wd = full(length_m, np.float64), full(width_m, np.float64)
            hx = 0.5 * (ln * np.abs(np.cos(h)) + wd * np.abs(np.sin(h)))
            hy = 0.5 * (ln * np.abs(np.sin(h)) + wd * np.abs(np.cos(h)))
            bounds: tuple[npt.NDArray[Any], ...] = (x - hx, y - hy, x + hx, y + hy)
        elif (
            xmin_m is not None and ymin_m is not None and xmax_m is not None and ymax_m is not None
        ):
            bounds = tuple(
                np.asarray(v, dtype=np.float64) for v in (xmin_m, ymin_m, xmax_m, ymax_m)
            )
        else:
            raise ParamError("detections need xmin_m..ymax_m or x_m, y_m, length_m, width_m")
        px = (
            np.full((n, 4), np.nan)
            if xyxy_px is None
            else np.asarray(xyxy_px, dtype=np.float64).reshape(n, 4)
        )
        return cls(
            id=np.arange(n, dtype=np.int64) if id is None else np.asarray(id, dtype=np.int64),
            flight_id=full(flight_id, object),
            frame_idx=np.asarray(frame_idx, dtype=np.int64),
            t=t_a,
            cls=full(cls_, object),
            score=full(score, np.float64),
            xmin_m=bounds[0],
            ymin_m=bounds[1],
            xmax_m=bounds[2],
            ymax_m=bounds[3],
            xmin_px=px[:, 0],
            ymin_px=px[:, 1],
            xmax_px=px[:, 2],
            ymax_px=px[:, 3],
            model=full(model, object),
            extra={k: np.asarray(v) for k, v in (extra or {}).items()},
        )

    @classmethod
    def empty(cls) -> Detections:
        """No rows."""
        z = np.zeros(0)
        return cls.from_columns(
            flight_id=np.zeros(0, object), frame_idx=np.zeros(0, np.int64), t=z,
            xmin_m=z, ymin_m=z, xmax_m=z, ymax_m=z, cls_=np.zeros(0, object),
            model=np.zeros(0, object), score=z,
        )  # fmt: skip

    @classmethod
    def concat(cls, parts: Sequence[Detections]) -> Detections:
        """Rows of every part in order; ``extra`` keeps the columns that all parts have."""
        if not parts:
            return cls.empty()
        cols, extra = _concat_columns(parts, (n for n, _ in cls._COLUMNS))
        return cls(**cols, extra=extra)

    def __getitem__(self, sel: Selector) -> Detections:
        return self._take(sel)

    @property
    def x_m(self) -> FloatArray:
        """Box centre, east."""
        return np.asarray(0.5 * (self.xmin_m + self.xmax_m))

    @property
    def y_m(self) -> FloatArray:
        """Box centre, north."""
        return np.asarray(0.5 * (self.ymin_m + self.ymax_m))

    def to_arrow(self) -> pa.Table:
        """One Arrow column per column (``extra`` columns too)."""
        cols = {**self._columns(), **self.extra}
        return pa.table({k: _arrow_value(v) for k, v in cols.items()})

    @classmethod
    def from_arrow(cls, table: pa.Table) -> Detections:
        """Inverse of :meth:`to_arrow`; columns beyond the fixed ones go to ``extra``."""
        names = [n for n, _ in cls._COLUMNS]
        missing = [n for n in names if n not in table.column_names]
        if missing:
            raise ParamError(f"expected detection columns {missing} in the table, found none")
        cols = {n: _from_arrow_value(table.column(n)) for n in names}
        extra = {
            n: _from_arrow_value(table.column(n)) for n in table.column_names if n not in names
        }
        return cls(**cols, extra=extra)

    def boxes_m(self) -> npt.NDArray[np.object_]:
        """The world boxes as shapely polygons."""
        return np.asarray(
            shapely.box(self.xmin_m, self.ymin_m, self.xmax_m, self.ymax_m), dtype=object
        )

    def to_geojson(self, region: Region) -> dict[str, Any]:
        """A GeoJSON FeatureCollection (WGS84) of the boxes with the columns a map shows
        (:data:`GEOJSON_COLUMNS` and the one-value ``extra`` columns)."""
        return _feature_collection(
            self.boxes_m(), _map_columns(self.to_arrow(), "detections"), region
        )

    def to_csv(self, path: str | Path) -> None:
        """Write the columns as CSV."""
        _write_csv(self.to_arrow(), path)


# ------------------------------------------------------------------------ sequences


@dataclass(frozen=True, eq=False)
class Sequences:
    """Ordered lists of detections (tracks), in CSR form over a pool of detections.

    Parameters
    ----------
    id : (S,) int64
        Unique sequence id.
    offsets : (S + 1,) int64
        Sequence ``k`` is ``members[offsets[k]:offsets[k + 1]]``; every sequence has at
        least one detection.
    members : (M,) int64
        Indices into ``detections``, in time order within each sequence.
    detections : Detections
        The pool that ``members`` indexes.
    extra : dict
        More per-sequence columns of length S.

    Derived per-sequence columns: ``start_t``, ``end_t``, ``duration_s``, ``length`` (number of
    detections), ``displacement_m`` (metres between the first and last box centres),
    ``first``/``last`` (pool indices of the first and last detection) and ``path()``.

    Examples
    --------
    >>> d = Detections.from_columns(flight_id="f", frame_idx=[0, 1, 0], t=[0.0, 1.0, 0.0],
    ...                             x_m=[0.0, 3.0, 9.0], y_m=[0.0, 4.0, 9.0],
    ...                             length_m=1.0, width_m=1.0)
    >>> s = Sequences.from_lists([7, 8], [[0, 1], [2]], d)
    >>> s.length.tolist(), s.displacement_m.tolist(), s.duration_s.tolist()
    ([2, 1], [5.0, 0.0], [1.0, 0.0])
    """

    id: IntArray
    offsets: IntArray
    members: IntArray
    detections: Detections
    extra: dict[str, npt.NDArray[Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        ids = np.asarray(self.id, dtype=np.int64)
        off = np.asarray(self.offsets, dtype=np.int64)
        mem = np.asarray(self.members, dtype=np.int64)
        if ids.ndim != 1 or off.shape != (len(ids) + 1,):
            raise ParamError(
                f"Sequences needs len(offsets) == len(id) + 1, got {off.shape} for {ids.shape}"
            )
        if off[0] != 0 or off[-1] != len(mem) or np.any(np.diff(off) < 1):
            raise ParamError(
                "Sequences offsets must start at 0, end at len(members) and grow by >= 1, "
                f"got {off.tolist()[:10]} for {len(mem)} members"
            )
        if len(mem) and (mem.min() < 0 or mem.max() >= len(self.detections)):
            raise ParamError(
                f"Sequences members must index the {len(self.detections)} pool detections, "
                f"got indices in [{mem.min()}, {mem.max()}]"
            )
        object.__setattr__(self, "id", ids)
        object.__setattr__(self, "offsets", off)
        object.__setattr__(self, "members", mem)
        fixed = {}
        for k, v in self.extra.items():
            a = np.asarray(v)
            if a.ndim < 1 or len(a) != len(ids):
                raise ParamError(f"Sequences.extra[{k!r}] must have {len(ids)} rows")
            fixed[k] = a
        object.__setattr__(self, "extra", fixed)

    @classmethod
    def from_lists(
        cls, ids: Sequence[int], members: Sequence[Sequence[int]], detections: Detections
    ) -> Sequences:
        """Build from one list of pool indices per sequence (sorted by time here)."""
        lengths = np.asarray([len(m) for m in members], dtype=np.int64)
        flat = (
            np.concatenate([np.asarray(m, dtype=np.int64) for m in members])
            if members
            else np.zeros(0, np.int64)
        )
        return cls.from_labels(
            np.repeat(np.asarray(ids, dtype=np.int64), lengths), flat, detections
        )

    @classmethod
    def from_labels(
        cls, labels: npt.ArrayLike, index: npt.ArrayLike, detections: Detections
    ) -> Sequences:
        """Group pool rows ``index`` by sequence id ``labels`` (vectorised).

        Sequences come out sorted by id; members within a sequence by ``(t, frame_idx)``.
        """
        lab = np.asarray(labels, dtype=np.int64)
        idx = np.asarray(index, dtype=np.int64)
        order = np.lexsort((detections.frame_idx[idx], detections.t[idx], lab))
        lab, idx = lab[order], idx[order]
        ids, starts = np.unique(lab, return_index=True)
        offsets = np.append(starts, len(lab)).astype(np.int64)
        return cls(ids, offsets, idx, detections)

    @classmethod
    def empty(cls) -> Sequences:
        """No sequences over an empty pool."""
        return cls(np.zeros(0, np.int64), np.zeros(1, np.int64), np.zeros(0, np.int64),
                   Detections.empty())  # fmt: skip

    @classmethod
    def concat(cls, parts: Sequence[Sequences]) -> Sequences:
        """All sequences of every part; the pools are concatenated."""
        if not parts:
            return cls.empty()
        pool = Detections.concat([p.detections for p in parts])
        base = np.cumsum([0] + [len(p.detections) for p in parts])
        mbase = np.cumsum([0] + [len(p.members) for p in parts])
        members = np.concatenate([p.members + b for p, b in zip(parts, base, strict=False)])
        offsets = np.concatenate(
            [[0]] + [p.offsets[1:] + b for p, b in zip(parts, mbase, strict=False)]
        )
        keys = set.intersection(*(set(p.extra) for p in parts))
        extra = {k: np.concatenate([p.extra[k] for p in parts]) for k in sorted(keys)}
        return cls(np.concatenate([p.id for p in parts]), offsets, members, pool, extra)

    def __len__(self) -> int:
        return len(self.id)

    def __getitem__(self, sel: Selector) -> Sequences:
        """The selected sequences, with a compacted pool holding only their detections."""
        if isinstance(sel, slice):
            sel = np.arange(len(self))[sel]
        sel = np.asarray(sel)
        if sel.dtype == np.bool_:
            if sel.shape != (len(self),):
                raise ParamError(
                    f"a Sequences mask must have shape ({len(self)},), got {sel.shape}"
                )
            sel = np.flatnonzero(sel)
        sel = sel.astype(np.int64)
        lengths = self.length[sel]
        starts = self.offsets[:-1][sel]
        # Position of every kept member: start of its sequence plus its rank in it.
        rank = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        old = self.members[np.repeat(starts, lengths) + rank]
        pool = self.detections[old]
        offsets = np.append(0, np.cumsum(lengths)).astype(np.int64)
        extra = {k: v[sel] for k, v in self.extra.items()}
        return Sequences(self.id[sel], offsets, np.arange(len(old), dtype=np.int64), pool, extra)

    # -------------------------------------------------------------- derived columns

    @property
    def length(self) -> IntArray:
        """Number of detections per sequence."""
        return np.diff(self.offsets)

    @property
    def first(self) -> IntArray:
        """Pool index of each sequence's first detection."""
        return self.members[self.offsets[:-1]]

    @property
    def last(self) -> IntArray:
        """Pool index of each sequence's last detection."""
        return self.members[self.offsets[1:] - 1]

    @property
    def start_t(self) -> FloatArray:
        """Time of the first detection."""
        return self.detections.t[self.first]

    @property
    def end_t(self) -> FloatArray:
        """Time of the last detection."""
        return self.detections.t[self.last]

    @property
    def duration_s(self) -> FloatArray:
        """Seconds from the first to the last detection."""
        return self.end_t - self.start_t

    @property
    def displacement_m(self) -> FloatArray:
        """Metres between the first and last box centres."""
        d = self.detections
        f, la = self.first, self.last
        # The centres of the end detections only (not of the whole pool); same arithmetic.
        x0, x1 = 0.5 * (d.xmin_m[f] + d.xmax_m[f]), 0.5 * (d.xmin_m[la] + d.xmax_m[la])
        y0, y1 = 0.5 * (d.ymin_m[f] + d.ymax_m[f]), 0.5 * (d.ymin_m[la] + d.ymax_m[la])
        return np.hypot(x1 - x0, y1 - y0)

    @property
    def sequence_of_member(self) -> IntArray:
        """For each entry of ``members``, the row (not id) of its sequence."""
        return np.repeat(np.arange(len(self), dtype=np.int64), self.length)

    def path(self) -> list[FloatArray]:
        """Per sequence, the ``(n, 2)`` box centres in time order (``[]`` with no sequences)."""
        if len(self) == 0:
            # np.split of no rows would give one empty piece: a path with no points.
            return []
        d = self.detections
        xy = np.column_stack([d.x_m[self.members], d.y_m[self.members]])
        return np.split(xy, self.offsets[1:-1])

    def signature(self) -> npt.NDArray[np.float64]:
        """Per sequence ``(id, length, start_t, end_t)``: what identifies a version of it.

        The id takes two columns (:func:`exact_id`): an id near 2**61 is not exact as one
        float.
        """
        rest = np.column_stack([self.length, self.start_t, self.end_t]).astype(np.float64)
        return np.column_stack([exact_id(self.id), rest])

    # ------------------------------------------------------------------- export

    def to_arrow(self) -> pa.Table:
        """One row per sequence: id, derived columns, detection ids, path and extra."""
        d = self.detections
        det_ids = np.split(d.id[self.members], self.offsets[1:-1]) if len(self) else []
        cols: dict[str, Any] = {
            "id": pa.array(self.id),
            "flight_id": _arrow_value(d.flight_id[self.first]),
            "cls": _arrow_value(d.cls[self.first]),
            "start_t": pa.array(self.start_t),
            "end_t": pa.array(self.end_t),
            "duration_s": pa.array(self.duration_s),
            "length": pa.array(self.length),
            "displacement_m": pa.array(self.displacement_m),
            "detection_ids": pa.array([a.tolist() for a in det_ids], type=pa.list_(pa.int64())),
            "path_m": pa.array(
                [p.ravel().tolist() for p in self.path()] if len(self) else [],
                type=pa.list_(pa.float64()),
            ),
        }
        cols.update({k: _arrow_value(v) for k, v in self.extra.items()})
        return pa.table(cols)

    def detection_table(self) -> pa.Table:
        """The pool's detections with a ``sequence_id`` column, one row per member."""
        t = self.detections[self.members].to_arrow()
        return t.append_column("sequence_id", pa.array(np.repeat(self.id, self.length)))

    @classmethod
    def from_arrow(cls, sequences: pa.Table, detections: pa.Table) -> Sequences:
        """Inverse of :meth:`detection_table` (the per-sequence table gives ``extra``)."""
        pool_t = detections.drop_columns(["sequence_id"])
        pool = Detections.from_arrow(pool_t)
        labels = np.asarray(detections.column("sequence_id").to_numpy())
        out = cls.from_labels(labels, np.arange(len(pool)), pool)
        fixed = {"id", "flight_id", "cls", "start_t", "end_t", "duration_s", "length",
                 "displacement_m", "detection_ids", "path_m"}  # fmt: skip
        extra_names = [n for n in sequences.column_names if n not in fixed]
        if extra_names:
            pos = {int(v): k for k, v in enumerate(sequences.column("id").to_numpy())}
            order = np.asarray([pos[int(i)] for i in out.id], dtype=np.int64)
            extra = {n: _from_arrow_value(sequences.column(n))[order] for n in extra_names}
            out = replace(out, extra=extra)
        return out

    def to_geojson(self, region: Region) -> dict[str, Any]:
        """A FeatureCollection of the paths (LineString; Point for one detection).

        The properties are the columns a map shows (:data:`GEOJSON_COLUMNS`), not the
        detection-id lists: those stay in the Parquet output.
        """
        geoms = np.asarray(
            [shapely.LineString(p) if len(p) > 1 else shapely.Point(p[0]) for p in self.path()],
            dtype=object,
        )
        return _feature_collection(geoms, _map_columns(self.to_arrow(), "sequences"), region)

    def to_csv(self, path: str | Path) -> None:
        """Write one row per sequence as CSV."""
        _write_csv(self.to_arrow().drop_columns(["path_m"]), path)


# --------------------------------------------------------------------------- matrix


@dataclass(frozen=True, eq=False)
class Matrix(_Columns):
    """Observations ``(i, j, t, value)`` of cells of a grid.

    Parameters
    ----------
    grid : Grid
        The cells (row 0 is south; see :mod:`skyquery.geo.grid`).
    i, j : (N,) int64
        Row and column of each observation.
    t : (N,) float64
        Observation time (NaN in a static matrix).
    value : (N,) float64
        The observed value; 0 means observed and empty.
    static : bool
        True when the matrix has no time axis: its values hold at all times.
    extra : dict
        More columns of length N.

    Examples
    --------
    >>> g = Grid((0.0, 0.0), 10.0, (2, 2))
    >>> m = Matrix.from_dense(g, [[0.0, 1.0], [2.0, 0.0]])
    >>> m.static, len(m), m.to_dense().tolist()
    (True, 4, [[0.0, 1.0], [2.0, 0.0]])
    """

    grid: Grid
    i: IntArray
    j: IntArray
    t: FloatArray
    value: FloatArray
    static: bool = False
    extra: dict[str, npt.NDArray[Any]] = field(default_factory=dict)

    _COLUMNS: ClassVar[tuple[tuple[str, str], ...]] = (
        ("i", "i"),
        ("j", "i"),
        ("t", "f"),
        ("value", "f"),
    )

    def __post_init__(self) -> None:
        self._check_columns()
        if len(self.i) and (
            self.i.min() < 0
            or self.j.min() < 0
            or self.i.max() >= self.grid.n_rows
            or self.j.max() >= self.grid.n_cols
        ):
            raise ParamError(f"Matrix cells must lie on the {self.grid.shape} grid")
        if self.static and len(self.t) and not np.all(np.isnan(self.t)):
            raise ParamError("a static Matrix has t = NaN in every row, got times")

    @classmethod
    def empty(cls, grid: Grid, static: bool = False) -> Matrix:
        """No observations on ``grid``."""
        z = np.zeros(0)
        return cls(grid, np.zeros(0, np.int64), np.zeros(0, np.int64), z, z, static)

    @classmethod
    def from_dense(cls, grid: Grid, values: npt.ArrayLike, *, keep_nan: bool = False) -> Matrix:
        """A static matrix with one row per cell of a ``(n_rows, n_cols)`` array (NaN: none)."""
        v = np.asarray(values, dtype=np.float64)
        if v.shape != grid.shape:
            raise ParamError(f"dense values must have shape {grid.shape}, got {v.shape}")
        ii, jj = np.nonzero(np.ones(grid.shape, bool) if keep_nan else ~np.isnan(v))
        return cls(grid, ii, jj, np.full(len(ii), np.nan), v[ii, jj], static=True)

    @classmethod
    def concat(cls, parts: Sequence[Matrix]) -> Matrix:
        """Rows of every part (one grid, one static flag)."""
        if not parts:
            raise ParamError("Matrix.concat needs at least one part to know the grid, got none")
        grid, static = parts[0].grid, parts[0].static
        if any(p.grid != grid or p.static != static for p in parts):
            raise ParamError("Matrix.concat needs parts on one grid with one static flag")
        cols, extra = _concat_columns(parts, (n for n, _ in cls._COLUMNS))
        return cls(grid, static=static, **cols, extra=extra)

    def __getitem__(self, sel: Selector) -> Matrix:
        return self._take(sel)

    @property
    def cell_id(self) -> IntArray:
        """``i * n_cols + j`` per row."""
        return self.i * self.grid.n_cols + self.j

    def sorted(self) -> Matrix:
        """Rows ordered by ``(i, j, t)``."""
        return self[np.lexsort((self.t, self.j, self.i))]

    def to_dense(self, fill: float = np.nan) -> FloatArray:
        """``(n_rows, n_cols)`` of each cell's latest value (``fill`` where unobserved)."""
        out = np.full(self.grid.shape, fill, dtype=np.float64)
        order = np.lexsort((np.nan_to_num(self.t, nan=-np.inf),))
        out[self.i[order], self.j[order]] = self.value[order]  # later rows win
        return out

    def to_arrow(self) -> pa.Table:
        """Columns ``i, j, cell_id, t, value`` and extra; the grid goes in the metadata."""
        cols = {"i": self.i, "j": self.j, "cell_id": self.cell_id, "t": self.t,
                "value": self.value, **self.extra}  # fmt: skip
        meta = {"grid": json.dumps(self.grid.to_dict()), "static": json.dumps(self.static)}
        return pa.table({k: _arrow_value(v) for k, v in cols.items()}).replace_schema_metadata(meta)

    @classmethod
    def from_arrow(cls, table: pa.Table) -> Matrix:
        """Inverse of :meth:`to_arrow` (needs its metadata)."""
        meta = table.schema.metadata or {}
        if b"grid" not in meta:
            raise ParamError("expected a matrix table with 'grid' metadata, found none")
        grid = Grid.from_dict(json.loads(meta[b"grid"]))
        static = bool(json.loads(meta.get(b"static", b"false")))
        fixed = {"i", "j", "cell_id", "t", "value"}
        extra = {n: _from_arrow_value(table.column(n)) for n in table.column_names
                 if n not in fixed}  # fmt: skip
        return cls(
            grid,
            _from_arrow_value(table.column("i")),
            _from_arrow_value(table.column("j")),
            _from_arrow_value(table.column("t")),
            _from_arrow_value(table.column("value")),
            static,
            extra,
        )

    def to_geojson(self, region: Region) -> dict[str, Any]:
        """A FeatureCollection of cell squares (WGS84) with ``i, j, t, value`` (and the
        one-value ``extra`` columns)."""
        geoms = self.grid.cell_polygons(self.cell_id) if len(self) else np.zeros(0, object)
        return _feature_collection(geoms, _map_columns(self.to_arrow(), "matrix"), region)

    def to_csv(self, path: str | Path) -> None:
        """Write the rows as CSV."""
        _write_csv(self.to_arrow(), path)


# ------------------------------------------------------------------------ footprints


@dataclass(frozen=True, eq=False)
class Footprints(_Columns):
    """Where each frame looked: its ground footprint polygon in region metres.

    Parameters
    ----------
    flight_id : (F,) str
    frame_idx : (F,) int64
    t : (F,) float64
    polygon : (F,) shapely polygons (object array)
    extra : dict
    """

    flight_id: StrArray
    frame_idx: IntArray
    t: FloatArray
    polygon: npt.NDArray[np.object_]
    extra: dict[str, npt.NDArray[Any]] = field(default_factory=dict)

    _COLUMNS: ClassVar[tuple[tuple[str, str], ...]] = (
        ("flight_id", "s"),
        ("frame_idx", "i"),
        ("t", "f"),
        ("polygon", "s"),
    )

    def __post_init__(self) -> None:
        self._check_columns()

    @classmethod
    def from_corners(
        cls,
        flight_id: npt.ArrayLike | str,
        frame_idx: npt.ArrayLike,
        t: npt.ArrayLike,
        corners_m: npt.ArrayLike,
    ) -> Footprints:
        """From ``(F, 4, 2)`` ground corners of each frame (image corners on the ground)."""
        c = np.asarray(corners_m, dtype=np.float64).reshape(-1, 4, 2)
        t_a = np.asarray(t, dtype=np.float64)
        fid = (
            np.full(len(t_a), flight_id, dtype=object)
            if isinstance(flight_id, str)
            else np.asarray(flight_id, dtype=object)
        )
        polys = np.asarray(shapely.polygons(c), dtype=object)
        return cls(fid, np.asarray(frame_idx, np.int64), t_a, polys)

    @classmethod
    def empty(cls) -> Footprints:
        """No frames."""
        return cls(np.zeros(0, object), np.zeros(0, np.int64), np.zeros(0), np.zeros(0, object))

    @classmethod
    def concat(cls, parts: Sequence[Footprints]) -> Footprints:
        """Frames of every part in order."""
        if not parts:
            return cls.empty()
        cols, extra = _concat_columns(parts, (n for n, _ in cls._COLUMNS))
        return cls(**cols, extra=extra)

    def __getitem__(self, sel: Selector) -> Footprints:
        return self._take(sel)

    def to_arrow(self) -> pa.Table:
        """Columns flight_id, frame_idx, t and ``footprint_wkb``."""
        return pa.table(
            {
                "flight_id": _arrow_value(self.flight_id),
                "frame_idx": pa.array(self.frame_idx),
                "t": pa.array(self.t),
                "footprint_wkb": pa.array(list(shapely.to_wkb(self.polygon)), type=pa.binary()),
            }
        )

    @classmethod
    def from_arrow(cls, table: pa.Table) -> Footprints:
        """Inverse of :meth:`to_arrow` (the store's frames table has the same columns)."""
        wkb = table.column("footprint_wkb").to_pylist()
        return cls(
            _from_arrow_value(table.column("flight_id")),
            _from_arrow_value(table.column("frame_idx")),
            _from_arrow_value(table.column("t")),
            np.asarray(shapely.from_wkb(wkb), dtype=object),
        )


#: Any dataframe an operator produces.
Frame = Detections | Sequences | Matrix


#: The fixed columns each frame type's GeoJSON keeps as properties: what a map shows. The
#: ``extra`` columns of one value per row are kept too; lists (detection ids, paths, pixel
#: boxes) are left to the Parquet output, where they cost a tenth as much.
GEOJSON_COLUMNS: Mapping[str, tuple[str, ...]] = {
    "detections": ("id", "flight_id", "frame_idx", "t", "cls", "score", "model"),
    "sequences": ("id", "flight_id", "cls", "start_t", "end_t", "duration_s", "length",
                  "displacement_m"),
    "matrix": ("i", "j", "t", "value"),
}  # fmt: skip

#: Fixed columns of each type's Arrow table that GeoJSON leaves out.
_NOT_ON_MAP: Mapping[str, frozenset[str]] = {
    "detections": frozenset(
        ["xmin_m", "ymin_m", "xmax_m", "ymax_m", "xmin_px", "ymin_px", "xmax_px", "ymax_px"]
    ),
    "sequences": frozenset(["detection_ids", "path_m"]),
    "matrix": frozenset(["cell_id"]),
}


def _map_columns(table: pa.Table, kind: str) -> pa.Table:
    """The columns of ``table`` that a GeoJSON map keeps: the fixed ones of ``kind`` and
    every other column of one scalar value per row."""
    keep = [
        c
        for c in table.column_names
        if c in GEOJSON_COLUMNS[kind]
        or (
            c not in _NOT_ON_MAP[kind]
            and not pa.types.is_nested(table.schema.field(c).type)
            and not pa.types.is_binary(table.schema.field(c).type)
        )
    ]
    return table.select(keep)


def _feature_collection(
    geoms_m: npt.NDArray[np.object_], props: pa.Table, region: Region
) -> dict[str, Any]:
    """GeoJSON features with geometries turned from region metres to lon/lat."""
    if len(geoms_m):
        coords = shapely.get_coordinates(geoms_m)
        lon, lat = region.to_lonlat(coords[:, 0], coords[:, 1])
        geoms = shapely.set_coordinates(
            np.asarray(geoms_m, dtype=object).copy(), np.column_stack([lon, lat])
        )
        gj = [json.loads(g) for g in shapely.to_geojson(geoms)]
    else:
        gj = []
    rows = props.to_pylist()
    feats = [
        {"type": "Feature", "geometry": g, "properties": _json_props(r)}
        for g, r in zip(gj, rows, strict=True)
    ]
    return {"type": "FeatureCollection", "features": feats}


def _json_props(row: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in row.items():
        if isinstance(v, float) and not np.isfinite(v):
            out[k] = None
        elif isinstance(v, bytes):
            continue
        else:
            out[k] = v
    return out


def frame_to_csv_text(frame: Frame) -> str:
    """The CSV text of a dataframe (what ``to_csv`` writes), for tests and previews."""
    buf = io.StringIO()
    table = frame.to_arrow()
    if isinstance(frame, Sequences):
        table = table.drop_columns(["path_m"])
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(table.column_names)
    for row in zip(*(c.to_pylist() for c in table.columns), strict=True):
        w.writerow([json.dumps(v) if isinstance(v, list) else v for v in row])
    return buf.getvalue()
