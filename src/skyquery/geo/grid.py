"""A regular square grid in a region's local frame: cell ids, centres, polygons.

Conventions
-----------
* ``origin_m = (x0, y0)`` is the grid's **lower-left (south-west) corner** in
  the region frame (x east, y north, metres).
* Row ``i`` indexes y and column ``j`` indexes x. **Row 0 is the southern-most
  row**, so cell ``(i, j)`` spans ``x0 + j*cell_m <= x < x0 + (j+1)*cell_m`` and
  ``y0 + i*cell_m <= y < y0 + (i+1)*cell_m``.
* Cells are half-open: a point on the boundary between two cells belongs to the
  cell to its east (or north). The grid's own outer east and north edges are
  closed, so the grid covers the closed rectangle ``bounds_m`` (the rule of
  :func:`numpy.histogram`). Points outside, or NaN, get ``-1``.
* A cell id is ``i * n_cols + j`` (row-major, starting in the south-west).
* Matrix values on the grid are arrays of shape ``(n_rows, n_cols)`` indexed
  ``values[i, j]``, so ``values[0]`` is the **southern** row. Images and
  north-up rasters store their **northern** row first: convert with
  :meth:`Grid.from_north_up` and :meth:`Grid.to_north_up` (a vertical flip)
  wherever the two meet.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from skyquery.arrays import BoolArray, FloatArray, IntArray
from skyquery.errors import GeoError

#: Relative slack when counting cells in :meth:`Grid.covering`, so that bounds
#: that are a whole number of cells wide up to rounding do not gain a cell.
_COVER_RTOL = 1e-9


@dataclass(frozen=True)
class Grid:
    """A regular grid of square cells in a region's local frame.

    Parameters
    ----------
    origin_m : (float, float)
        ``(x0, y0)``, the lower-left (south-west) corner in local metres.
    cell_m : float
        Side of a cell in metres, ``> 0``.
    shape : (int, int)
        ``(n_rows, n_cols)``, each ``>= 1``. Rows run south to north.

    Examples
    --------
    >>> g = Grid(origin_m=(0.0, 0.0), cell_m=10.0, shape=(4, 5))
    >>> i, j = g.cell_of([15.0, 99.0], [32.0, 5.0])
    >>> i.tolist(), j.tolist()
    ([3, -1], [1, -1])
    >>> g.cell_id([15.0], [32.0]).tolist()
    [16]
    """

    origin_m: tuple[float, float]
    cell_m: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        try:
            x0, y0 = (float(v) for v in self.origin_m)
        except (TypeError, ValueError) as e:
            raise GeoError(
                f"Grid origin_m must be two numbers (x0, y0), got {self.origin_m!r}"
            ) from e
        if not (math.isfinite(x0) and math.isfinite(y0)):
            raise GeoError(f"Grid origin_m must be finite, got {self.origin_m!r}")
        try:
            cell = float(self.cell_m)
        except (TypeError, ValueError) as e:
            raise GeoError(f"Grid cell_m must be a number, got {self.cell_m!r}") from e
        if not (math.isfinite(cell) and cell > 0.0):
            raise GeoError(f"Grid cell_m must be a finite number > 0, got {self.cell_m!r}")
        shape = tuple(self.shape) if isinstance(self.shape, tuple | list) else ()
        if (
            len(shape) != 2
            or not all(isinstance(n, int | np.integer) and not isinstance(n, bool) for n in shape)
            or min(shape) < 1
        ):
            raise GeoError(
                f"Grid shape must be two integers (n_rows, n_cols) >= 1, got {self.shape!r}"
            )
        object.__setattr__(self, "origin_m", (x0, y0))
        object.__setattr__(self, "cell_m", cell)
        object.__setattr__(self, "shape", (int(shape[0]), int(shape[1])))

    # ------------------------------------------------------------------ build

    @classmethod
    def covering(cls, bounds_m: tuple[float, float, float, float], cell_m: float) -> Grid:
        """The smallest grid of ``cell_m`` cells anchored at ``(xmin, ymin)`` covering bounds.

        Parameters
        ----------
        bounds_m : (xmin, ymin, xmax, ymax)
            Local metres, ``xmax > xmin`` and ``ymax > ymin``.
        cell_m : float
            Cell side in metres.

        Examples
        --------
        >>> Grid.covering((0.0, 0.0, 25.0, 10.0), 10.0).shape
        (1, 3)
        """
        try:
            xmin, ymin, xmax, ymax = (float(v) for v in bounds_m)
        except (TypeError, ValueError) as e:
            raise GeoError(
                f"bounds_m must be four numbers (xmin, ymin, xmax, ymax), got {bounds_m!r}"
            ) from e
        if not all(math.isfinite(v) for v in (xmin, ymin, xmax, ymax)):
            raise GeoError(f"bounds_m must be finite, got {bounds_m!r}")
        if not (xmax > xmin and ymax > ymin):
            raise GeoError(f"bounds_m must have xmax > xmin and ymax > ymin, got {bounds_m!r}")
        if not (isinstance(cell_m, int | float) and math.isfinite(cell_m) and cell_m > 0):
            raise GeoError(f"Grid cell_m must be a finite number > 0, got {cell_m!r}")
        n_cols = max(1, math.ceil((xmax - xmin) / cell_m * (1.0 - _COVER_RTOL)))
        n_rows = max(1, math.ceil((ymax - ymin) / cell_m * (1.0 - _COVER_RTOL)))
        return cls(origin_m=(xmin, ymin), cell_m=float(cell_m), shape=(n_rows, n_cols))

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: ``{"origin_m": [x0, y0], "cell_m": c, "shape": [rows, cols]}``."""
        return {
            "origin_m": [self.origin_m[0], self.origin_m[1]],
            "cell_m": self.cell_m,
            "shape": [self.n_rows, self.n_cols],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Grid:
        """Inverse of :meth:`to_dict`."""
        if not isinstance(d, Mapping):
            raise GeoError(f"a grid must be a JSON object, got {type(d).__name__}")
        missing = [k for k in ("origin_m", "cell_m", "shape") if k not in d]
        if missing:
            raise GeoError(
                "a grid needs keys 'origin_m', 'cell_m' and 'shape', "
                f"missing {missing} in {dict(d)!r}"
            )
        shape = d["shape"]
        if not isinstance(shape, list | tuple):
            raise GeoError(f"Grid shape must be two integers (n_rows, n_cols) >= 1, got {shape!r}")
        origin = d["origin_m"]
        if not isinstance(origin, list | tuple):
            raise GeoError(f"Grid origin_m must be two numbers (x0, y0), got {origin!r}")
        return cls(origin_m=tuple(origin), cell_m=d["cell_m"], shape=tuple(shape))

    # ------------------------------------------------------------- properties

    @property
    def n_rows(self) -> int:
        """Number of rows (along y, south to north)."""
        return self.shape[0]

    @property
    def n_cols(self) -> int:
        """Number of columns (along x, west to east)."""
        return self.shape[1]

    @property
    def n_cells(self) -> int:
        """``n_rows * n_cols``."""
        return self.shape[0] * self.shape[1]

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the whole grid in local metres."""
        x0, y0 = self.origin_m
        return (x0, y0, x0 + self.n_cols * self.cell_m, y0 + self.n_rows * self.cell_m)

    @property
    def cell_area_m2(self) -> float:
        """Area of one cell in square metres."""
        return self.cell_m * self.cell_m

    # ----------------------------------------------------- point -> cell

    def cell_of(self, x_m: npt.ArrayLike, y_m: npt.ArrayLike) -> tuple[IntArray, IntArray]:
        """Row and column of the cell holding each point; ``(-1, -1)`` outside the grid.

        Parameters
        ----------
        x_m, y_m : array_like
            Local metres, one shape.

        Returns
        -------
        i, j : int64 arrays of the input shape
            See the module docstring for the boundary rule.
        """
        x = np.asarray(x_m, dtype=np.float64)
        y = np.asarray(y_m, dtype=np.float64)
        if x.shape != y.shape:
            raise GeoError(f"x_m and y_m must have one shape, got {x.shape} and {y.shape}")
        xmin, ymin, xmax, ymax = self.bounds_m
        with np.errstate(invalid="ignore"):
            inside = (x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax)
            fj = np.floor((x - xmin) / self.cell_m)
            fi = np.floor((y - ymin) / self.cell_m)
        # The closed outer edge (and rounding just below it) lands in the last cell.
        j = np.clip(np.where(inside, fj, 0.0), 0, self.n_cols - 1).astype(np.int64)
        i = np.clip(np.where(inside, fi, 0.0), 0, self.n_rows - 1).astype(np.int64)
        i[~inside] = -1
        j[~inside] = -1
        return i, j

    def cell_id(self, x_m: npt.ArrayLike, y_m: npt.ArrayLike) -> IntArray:
        """Id of the cell holding each point; ``-1`` outside the grid."""
        i, j = self.cell_of(x_m, y_m)
        return np.where(i >= 0, i * self.n_cols + j, -1).astype(np.int64)

    # ----------------------------------------------------- id <-> (i, j)

    def ij_to_id(self, i: npt.ArrayLike, j: npt.ArrayLike) -> IntArray:
        """Cell ids of rows ``i`` and columns ``j`` (vectorised; every index must exist)."""
        i_a = self._index_array(i, "row index i")
        j_a = self._index_array(j, "column index j")
        if i_a.shape != j_a.shape:
            raise GeoError(f"i and j must have one shape, got {i_a.shape} and {j_a.shape}")
        self._check_range(i_a, self.n_rows, "row index i")
        self._check_range(j_a, self.n_cols, "column index j")
        return np.asarray(i_a * self.n_cols + j_a, dtype=np.int64)

    def id_to_ij(self, cell_id: npt.ArrayLike) -> tuple[IntArray, IntArray]:
        """Rows and columns of cell ids (vectorised; every id must exist)."""
        ids = self._index_array(cell_id, "cell id")
        self._check_range(ids, self.n_cells, "cell id")
        i, j = np.divmod(ids, self.n_cols)
        return i.astype(np.int64), j.astype(np.int64)

    # ------------------------------------------------- centres and polygons

    def centre_m(self, i: npt.ArrayLike, j: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Local ``(x, y)`` of the centres of cells ``(i, j)`` (vectorised)."""
        ids = self.ij_to_id(i, j)
        return self.id_centre_m(ids)

    def id_centre_m(self, cell_id: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Local ``(x, y)`` of the centres of cells by id (vectorised)."""
        i, j = self.id_to_ij(cell_id)
        x = self.origin_m[0] + (j + 0.5) * self.cell_m
        y = self.origin_m[1] + (i + 0.5) * self.cell_m
        return x.astype(np.float64), y.astype(np.float64)

    def centres_m(self) -> tuple[FloatArray, FloatArray]:
        """Centres of every cell as two ``(n_rows, n_cols)`` arrays ``x[i, j]``, ``y[i, j]``."""
        xs = self.origin_m[0] + (np.arange(self.n_cols, dtype=np.float64) + 0.5) * self.cell_m
        ys = self.origin_m[1] + (np.arange(self.n_rows, dtype=np.float64) + 0.5) * self.cell_m
        x, y = np.meshgrid(xs, ys)
        return x, y

    def cell_polygons(self, cell_id: npt.ArrayLike) -> npt.NDArray[np.object_]:
        """Shapely boxes of cells by id (vectorised), counter-clockwise from the south-east."""
        i, j = self.id_to_ij(cell_id)
        x0 = self.origin_m[0] + j * self.cell_m
        y0 = self.origin_m[1] + i * self.cell_m
        return np.asarray(
            shapely.box(x0, y0, x0 + self.cell_m, y0 + self.cell_m, ccw=True), dtype=object
        )

    def cell_polygon(self, cell_id: int) -> Polygon:
        """The shapely box of one cell."""
        poly: Polygon = self.cell_polygons(np.asarray([cell_id]))[0]
        return poly

    # --------------------------------------------------- polygons -> cells

    def cells_in_polygon(self, poly: BaseGeometry) -> IntArray:
        """Sorted ids of the cells whose centre lies inside (or on the edge of) ``poly``.

        ``poly`` is any shapely geometry in local metres (a camera footprint, a
        lot). Only the cells under its bounding box are tested, all at once.
        """
        ids = self._window_ids(poly)
        if ids.size == 0:
            return ids
        x, y = self.id_centre_m(ids)
        return ids[shapely.intersects_xy(poly, x, y)]

    def coverage_fraction(self, poly: BaseGeometry) -> tuple[IntArray, FloatArray]:
        """Cells that ``poly`` overlaps and the fraction of each cell's area it covers.

        Returns
        -------
        ids : int64 array
            Sorted ids of the cells with a covered fraction ``> 0``.
        fraction : float64 array
            Covered area over cell area, in ``(0, 1]``.
        """
        ids = self._window_ids(poly)
        if ids.size == 0:
            return ids, np.zeros(0, dtype=np.float64)
        area = shapely.area(shapely.intersection(self.cell_polygons(ids), poly))
        frac = np.minimum(np.asarray(area, dtype=np.float64) / self.cell_area_m2, 1.0)
        keep = frac > 0.0
        return ids[keep], frac[keep]

    def mask_of(self, cell_id: npt.ArrayLike) -> BoolArray:
        """A ``(n_rows, n_cols)`` boolean array that is true at the given cell ids."""
        ids = self._index_array(cell_id, "cell id")
        self._check_range(ids, self.n_cells, "cell id")
        mask = np.zeros(self.n_cells, dtype=np.bool_)
        mask[ids.ravel()] = True
        return mask.reshape(self.shape)

    # ------------------------------------------------------- orientation

    def from_north_up(self, values: npt.ArrayLike) -> npt.NDArray[Any]:
        """Reorder a north-up array (row 0 = north, as images store it) to grid rows."""
        return self._flip(values, "north-up array")

    def to_north_up(self, values: npt.ArrayLike) -> npt.NDArray[Any]:
        """Reorder grid-ordered values (row 0 = south) to north-up, for images and rasters."""
        return self._flip(values, "grid values")

    # ----------------------------------------------------------- private

    def _flip(self, values: npt.ArrayLike, what: str) -> npt.NDArray[Any]:
        a = np.asarray(values)
        if a.shape[:2] != self.shape:
            raise GeoError(f"{what} must have shape {self.shape} (rows, cols), got {a.shape}")
        return np.ascontiguousarray(a[::-1])

    def _window_ids(self, poly: BaseGeometry) -> IntArray:
        """Ids of the cells under the bounding box of ``poly``, clipped to the grid."""
        if not isinstance(poly, BaseGeometry):
            raise GeoError(
                f"expected a shapely geometry in local metres, got {type(poly).__name__}"
            )
        if poly.is_empty:
            return np.zeros(0, dtype=np.int64)
        bxmin, bymin, bxmax, bymax = poly.bounds
        gxmin, gymin, gxmax, gymax = self.bounds_m
        if bxmax < gxmin or bxmin > gxmax or bymax < gymin or bymin > gymax:
            return np.zeros(0, dtype=np.int64)
        c = self.cell_m
        j0 = max(0, math.floor((bxmin - gxmin) / c))
        j1 = min(self.n_cols - 1, math.floor((bxmax - gxmin) / c))
        i0 = max(0, math.floor((bymin - gymin) / c))
        i1 = min(self.n_rows - 1, math.floor((bymax - gymin) / c))
        ii, jj = np.meshgrid(
            np.arange(i0, i1 + 1, dtype=np.int64),
            np.arange(j0, j1 + 1, dtype=np.int64),
            indexing="ij",
        )
        return (ii * self.n_cols + jj).ravel()

    @staticmethod
    def _index_array(v: npt.ArrayLike, what: str) -> IntArray:
        a = np.asarray(v)
        if a.dtype.kind not in "iu":
            if (
                a.dtype.kind == "f"
                and a.size
                and np.all(np.isfinite(a))
                and np.all(a == np.round(a))
            ):
                return a.astype(np.int64)
            if a.size == 0:
                return a.astype(np.int64)
            raise GeoError(f"{what} must be integers, got an array of dtype {a.dtype}")
        return a.astype(np.int64)

    @staticmethod
    def _check_range(a: IntArray, n: int, what: str) -> None:
        if a.size and (a.min() < 0 or a.max() >= n):
            bad = a[(a < 0) | (a >= n)].ravel()[0]
            raise GeoError(f"{what} must be in [0, {n - 1}], got {int(bad)}")
