"""Matrix: observations ``(i, j, t, value)`` of the cells of a grid.

A cell observed with no objects has a row with value 0; a cell never observed has no row:
"zero" and "not seen" are different things. A *static* matrix (from ``Aggregate``, ``Thin``,
``Import``) has ``t = NaN`` in every row and holds at all times.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from skyquery.arrays import FloatArray, IntArray
from skyquery.engine.dataframes._columns import (
    Columns,
    Selector,
    arrow_value,
    concat_columns,
    from_arrow_value,
    write_csv,
)
from skyquery.engine.dataframes._geojson import feature_collection, map_columns
from skyquery.errors import ParamError
from skyquery.geo.crs import Region
from skyquery.geo.grid import Grid


@dataclass(frozen=True, eq=False)
class Matrix(Columns):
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
        cols, extra = concat_columns(parts, (n for n, _ in cls._COLUMNS))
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
        return pa.table({k: arrow_value(v) for k, v in cols.items()}).replace_schema_metadata(meta)

    @classmethod
    def from_arrow(cls, table: pa.Table) -> Matrix:
        """Inverse of :meth:`to_arrow` (needs its metadata)."""
        meta = table.schema.metadata or {}
        if b"grid" not in meta:
            raise ParamError("expected a matrix table with 'grid' metadata, found none")
        grid = Grid.from_dict(json.loads(meta[b"grid"]))
        static = bool(json.loads(meta.get(b"static", b"false")))
        fixed = {"i", "j", "cell_id", "t", "value"}
        extra = {n: from_arrow_value(table.column(n)) for n in table.column_names
                 if n not in fixed}  # fmt: skip
        return cls(
            grid,
            from_arrow_value(table.column("i")),
            from_arrow_value(table.column("j")),
            from_arrow_value(table.column("t")),
            from_arrow_value(table.column("value")),
            static,
            extra,
        )

    def to_geojson(self, region: Region) -> dict[str, Any]:
        """A FeatureCollection of cell squares (WGS84) with ``i, j, t, value`` (and the
        one-value ``extra`` columns)."""
        geoms = self.grid.cell_polygons(self.cell_id) if len(self) else np.zeros(0, object)
        return feature_collection(geoms, map_columns(self.to_arrow(), "matrix"), region)

    def to_csv(self, path: str | Path) -> None:
        """Write the rows as CSV."""
        write_csv(self.to_arrow(), path)
