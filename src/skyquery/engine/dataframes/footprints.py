"""Footprints: where each frame of a flight looked, as its ground polygon in region metres.

The footprint answers "was this place visible at time t?", which Merge, ToMatrix (zero
observations) and the priorities need. Its Arrow table has the store's frame columns.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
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
)


@dataclass(frozen=True, eq=False)
class Footprints(Columns):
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
        cols, extra = concat_columns(parts, (n for n, _ in cls._COLUMNS))
        return cls(**cols, extra=extra)

    def __getitem__(self, sel: Selector) -> Footprints:
        return self._take(sel)

    def to_arrow(self) -> pa.Table:
        """Columns flight_id, frame_idx, t and ``footprint_wkb``."""
        return pa.table(
            {
                "flight_id": arrow_value(self.flight_id),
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
            from_arrow_value(table.column("flight_id")),
            from_arrow_value(table.column("frame_idx")),
            from_arrow_value(table.column("t")),
            np.asarray(shapely.from_wkb(wkb), dtype=object),
        )
