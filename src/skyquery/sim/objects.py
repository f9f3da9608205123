"""The columnar state of the world's objects (cars, pedestrians) at one instant."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from skyquery.arrays import FloatArray
from skyquery.errors import ParamError

#: Object classes, in the order of their integer codes (new classes go at the end).
CLASSES: tuple[str, ...] = ("car", "pedestrian", "cyclist")
CLASS_ID: dict[str, int] = {c: i for i, c in enumerate(CLASSES)}


@dataclass(frozen=True)
class ObjectStates:
    """Parallel columns describing objects on the ground at one time.

    Parameters
    ----------
    object_id : (N,) int64
        Stable id of each object over the whole scenario.
    cls : (N,) int64
        Class code into :data:`CLASSES`.
    x_m, y_m : (N,) float64
        Centre in the region frame.
    heading_rad : (N,) float64
        Direction of the object's front, counter-clockwise from east.
    length_m, width_m, height_m : (N,) float64
        Extent along the heading, across it, and up (for shadows).
    rgb : (N, 3) uint8
        Body colour.
    """

    object_id: npt.NDArray[np.int64]
    cls: npt.NDArray[np.int64]
    x_m: FloatArray
    y_m: FloatArray
    heading_rad: FloatArray
    length_m: FloatArray
    width_m: FloatArray
    height_m: FloatArray
    rgb: npt.NDArray[np.uint8]

    def __post_init__(self) -> None:
        n = len(self.object_id)
        for name in ("cls", "x_m", "y_m", "heading_rad", "length_m", "width_m", "height_m", "rgb"):
            if len(getattr(self, name)) != n:
                raise ParamError(
                    f"object column {name!r} must have {n} rows like 'object_id', "
                    f"got {len(getattr(self, name))}"
                )

    def __len__(self) -> int:
        return len(self.object_id)

    @classmethod
    def empty(cls) -> ObjectStates:
        """No objects."""
        z = np.zeros(0, dtype=np.float64)
        zi = np.zeros(0, dtype=np.int64)
        return cls(zi, zi, z, z, z, z, z, z, np.zeros((0, 3), dtype=np.uint8))

    @classmethod
    def concat(cls, parts: Sequence[ObjectStates]) -> ObjectStates:
        """Stack several tables."""
        if not parts:
            return cls.empty()
        return cls(
            *(
                np.concatenate([getattr(p, f) for p in parts])
                for f in (
                    "object_id",
                    "cls",
                    "x_m",
                    "y_m",
                    "heading_rad",
                    "length_m",
                    "width_m",
                    "height_m",
                    "rgb",
                )
            )
        )

    def select(self, mask: npt.ArrayLike) -> ObjectStates:
        """Rows by boolean mask or index array."""
        m = np.asarray(mask)
        return ObjectStates(
            self.object_id[m],
            self.cls[m],
            self.x_m[m],
            self.y_m[m],
            self.heading_rad[m],
            self.length_m[m],
            self.width_m[m],
            self.height_m[m],
            self.rgb[m],
        )

    def corners_m(self) -> npt.NDArray[np.float64]:
        """Ground footprint corners, (N, 4, 2): front-left, front-right, rear-right, rear-left."""
        c, s = np.cos(self.heading_rad), np.sin(self.heading_rad)
        hl, hw = self.length_m / 2, self.width_m / 2
        # Local (along, left) offsets of the four corners.
        a = np.array([1.0, 1.0, -1.0, -1.0])[None, :] * hl[:, None]
        b = np.array([1.0, -1.0, -1.0, 1.0])[None, :] * hw[:, None]
        x = self.x_m[:, None] + a * c[:, None] - b * s[:, None]
        y = self.y_m[:, None] + a * s[:, None] + b * c[:, None]
        return np.stack([x, y], axis=-1)
