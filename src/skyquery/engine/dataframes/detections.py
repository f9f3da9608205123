"""Detections: detected objects, one row each, with world boxes in region metres.

The boxes are axis-aligned bounds in the region frame (``xmin_m`` .. ``ymax_m``, the store's
columns); the centre (``x_m``, ``y_m``) is derived. A box given as centre, size and heading
(:meth:`Detections.from_columns`) is stored as its bounds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import shapely

from skyquery.arrays import FloatArray, IntArray
from skyquery.arrays import ObjectArray as StrArray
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


@dataclass(frozen=True, eq=False)
class Detections(Columns):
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
        cols, extra = concat_columns(parts, (n for n, _ in cls._COLUMNS))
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
        return pa.table({k: arrow_value(v) for k, v in cols.items()})

    @classmethod
    def from_arrow(cls, table: pa.Table) -> Detections:
        """Inverse of :meth:`to_arrow`; columns beyond the fixed ones go to ``extra``."""
        names = [n for n, _ in cls._COLUMNS]
        missing = [n for n in names if n not in table.column_names]
        if missing:
            raise ParamError(f"expected detection columns {missing} in the table, found none")
        cols = {n: from_arrow_value(table.column(n)) for n in names}
        extra = {n: from_arrow_value(table.column(n)) for n in table.column_names if n not in names}
        return cls(**cols, extra=extra)

    def boxes_m(self) -> npt.NDArray[np.object_]:
        """The world boxes as shapely polygons."""
        return np.asarray(
            shapely.box(self.xmin_m, self.ymin_m, self.xmax_m, self.ymax_m), dtype=object
        )

    def to_geojson(self, region: Region) -> dict[str, Any]:
        """A GeoJSON FeatureCollection (WGS84) of the boxes with the columns a map shows
        (:data:`GEOJSON_COLUMNS` and the one-value ``extra`` columns)."""
        return feature_collection(
            self.boxes_m(), map_columns(self.to_arrow(), "detections"), region
        )

    def to_csv(self, path: str | Path) -> None:
        """Write the columns as CSV."""
        write_csv(self.to_arrow(), path)
