"""Sequences: ordered lists of detections (tracks), in CSR form over a pool of detections.

Sequence ``k`` is ``detections[members[offsets[k]:offsets[k+1]]]``, ordered by time. The
derived columns (``start_t``, ``duration_s``, ``displacement_m``, ...) are computed from the
pool, never stored. :func:`share_rows` selects sequences without copying their pool.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import shapely

from skyquery.arrays import FloatArray, IntArray
from skyquery.engine.dataframes._columns import (
    Selector,
    arrow_value,
    exact_id,
    from_arrow_value,
    write_csv,
)
from skyquery.engine.dataframes._geojson import feature_collection, map_columns
from skyquery.engine.dataframes.detections import Detections
from skyquery.errors import ParamError
from skyquery.geo.crs import Region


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
            "flight_id": arrow_value(d.flight_id[self.first]),
            "cls": arrow_value(d.cls[self.first]),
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
        cols.update({k: arrow_value(v) for k, v in self.extra.items()})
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
            extra = {n: from_arrow_value(sequences.column(n))[order] for n in extra_names}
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
        return feature_collection(geoms, map_columns(self.to_arrow(), "sequences"), region)

    def to_csv(self, path: str | Path) -> None:
        """Write one row per sequence as CSV."""
        write_csv(self.to_arrow().drop_columns(["path_m"]), path)


def share_rows(seqs: Sequences, rows: IntArray) -> Sequences:
    """Sequences ``rows`` of ``seqs`` over the same pool (only the CSR arrays are gathered).

    The rows, as :meth:`Sequences.to_arrow` shows them, equal ``seqs[rows]``; nothing of
    the pool is copied, whatever share of it the rows hold. Strictly ascending rows in long
    runs (what a filter keeps) are copied as one slice of members per run of consecutive
    rows instead of gathered member by member.
    """
    rows = np.asarray(rows, dtype=np.int64)
    lengths = seqs.length[rows]
    step = np.diff(rows)
    brk = np.flatnonzero(step != 1) + 1
    # One slice per run pays only when runs are long: a Python step per run, not per row.
    if len(rows) and bool(np.all(step > 0)) and 4 * (len(brk) + 1) <= len(rows):
        lo = seqs.offsets[rows[np.append(0, brk)]].tolist()
        hi = seqs.offsets[rows[np.append(brk, len(rows)) - 1] + 1].tolist()
        members = np.concatenate([seqs.members[a:b] for a, b in zip(lo, hi, strict=True)])
    else:
        starts = seqs.offsets[:-1][rows]
        rank = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        members = seqs.members[np.repeat(starts, lengths) + rank]
    offsets = np.append(0, np.cumsum(lengths)).astype(np.int64)
    extra = {k: v[rows] for k, v in seqs.extra.items()}
    return Sequences(seqs.id[rows], offsets, members, seqs.detections, extra)
