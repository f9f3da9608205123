"""What the dataframe types share: the column machinery, the type aliases, Arrow and CSV.

Private to :mod:`skyquery.engine.dataframes`. :class:`Columns` checks and selects parallel
columns named by a class's ``_COLUMNS``; :func:`arrow_value` / :func:`from_arrow_value` turn
one column into an Arrow array and back; :func:`write_csv` is the one CSV writer of every
dataframe type.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from skyquery.errors import ParamError

Selector = npt.ArrayLike | slice

_T = TypeVar("_T", bound="Columns")

KIND_DTYPE: dict[str, Any] = {"i": np.int64, "f": np.float64, "s": np.object_}


def as_column(v: Any, kind: str, name: str, owner: str) -> npt.NDArray[Any]:
    a = np.asarray(v, dtype=KIND_DTYPE[kind])
    if a.ndim != 1:
        raise ParamError(f"{owner}.{name} must be a 1-D column, got shape {a.shape}")
    return a


def exact_id(ids: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Int64 ids as two float columns that hold them exactly (high and low 31 bits)."""
    a = np.asarray(ids, dtype=np.int64)
    return np.column_stack([a >> 31, a & np.int64(2**31 - 1)]).astype(np.float64)


class Columns:
    """Shared machinery: parallel columns named by ``_COLUMNS`` plus ``extra``."""

    extra: dict[str, npt.NDArray[Any]]

    #: (name, kind) with kind ``i`` int64, ``f`` float64, ``s`` str objects.
    _COLUMNS: ClassVar[tuple[tuple[str, str], ...]] = ()

    def _check_columns(self) -> None:
        owner = type(self).__name__
        n: int | None = None
        for name, kind in self._COLUMNS:
            a = as_column(getattr(self, name), kind, name, owner)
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


def concat_columns(
    parts: Sequence[Columns], names: Iterable[str]
) -> tuple[dict[str, Any], dict[str, Any]]:
    cols = {n: np.concatenate([getattr(p, n) for p in parts]) for n in names}
    keys = set.intersection(*(set(p.extra) for p in parts)) if parts else set()
    extra = {
        k: np.concatenate([p.extra[k] for p in parts])
        for k in sorted(keys, key=list(parts[0].extra).index)
    }
    return cols, extra


def arrow_value(a: npt.NDArray[Any]) -> pa.Array:
    if a.dtype == np.object_:
        return pa.array([None if v is None else str(v) for v in a], type=pa.string())
    if a.ndim > 1:
        return pa.array(list(a))
    return pa.array(a)


def from_arrow_value(col: pa.ChunkedArray | pa.Array) -> npt.NDArray[Any]:
    if pa.types.is_string(col.type) or pa.types.is_large_string(col.type):
        return np.asarray(col.to_pylist(), dtype=object)
    if pa.types.is_list(col.type) or pa.types.is_fixed_size_list(col.type):
        return np.asarray(col.to_pylist())
    return np.asarray(col.to_numpy(zero_copy_only=False))


def write_csv(table: pa.Table, path: str | Path) -> None:
    """Write an Arrow table as CSV (lists as JSON text) with Python's csv module."""
    cols = [c.to_pylist() for c in table.columns]
    with open(path, "w", encoding="utf-8", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(table.column_names)
        for row in zip(*cols, strict=True):
            w.writerow([json.dumps(v) if isinstance(v, list) else v for v in row])
