"""The frames table: one row per aligned frame, typed, and its one ``frames.csv`` writer.

A :class:`FramesTable` holds the columns of DESIGN.md's frames table (less the flight id):
``frame_idx``, ``t``, the pose ``x_m, y_m, h_m, yaw_rad``, ``H_img_to_world`` (N, 3, 3),
the footprint polygon, ``align_quality``, ``align_reason`` and the aligner's ``method``.
The aligners' results become one (:meth:`FramesTable.from_frames`), the store keeps it
(:meth:`skyquery.store.Catalog.put_frames`), and :meth:`FramesTable.write_csv` is the only
writer of ``frames.csv`` (video flights and photo sets alike). Only ``frame_idx`` and ``t``
are required; an absent optional column is ``None`` (unknown: NULL in the store).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import Polygon

from skyquery.align.types import FramePose
from skyquery.arrays import FloatArray, IntArray, ObjectArray
from skyquery.errors import GeoError, ParamError
from skyquery.geo.camera import Camera, Intrinsics

#: The columns of ``frames.csv``, in order (``H0..H8`` is ``H_img_to_world`` row-major).
CSV_HEADER: tuple[str, ...] = (
    "frame_idx", "t", "x_m", "y_m", "h_m", "yaw_rad", *(f"H{i}" for i in range(9)),
    "align_quality", "align_reason", "method", "footprint_wkt",
)  # fmt: skip

_FLOAT_COLUMNS = ("t", "x_m", "y_m", "h_m", "yaw_rad", "align_quality")
_OBJECT_COLUMNS = ("footprint", "align_reason", "method")


@dataclass(frozen=True, eq=False)
class FramesTable:
    """Aligned frames as columns, one row per frame (validated and typed on construction).

    Parameters
    ----------
    frame_idx : (N,) int64
        Index of each frame in its video (or photo in its set); unique.
    t : (N,) float64
        Unix seconds.
    x_m, y_m, h_m, yaw_rad : (N,) float64, optional
        The pose in the region frame (NaN for a frame without one).
    H_img_to_world : (N, 3, 3) float64, optional
        Full-resolution undistorted pixels to ground metres (an (N, 9) input is reshaped).
    footprint : (N,) object, optional
        Shapely polygons in region metres (``None`` for a frame without one).
    align_quality : (N,) float64, optional
        0 (a guess) to 1 (many consistent image matches).
    align_reason, method : (N,) object, optional
        Why a frame fell back (``"ok"`` otherwise), and the aligner's name.
    """

    frame_idx: IntArray
    t: FloatArray
    x_m: FloatArray | None = None
    y_m: FloatArray | None = None
    h_m: FloatArray | None = None
    yaw_rad: FloatArray | None = None
    H_img_to_world: FloatArray | None = None
    footprint: ObjectArray | None = None
    align_quality: FloatArray | None = None
    align_reason: ObjectArray | None = None
    method: ObjectArray | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "frame_idx", _int_column(self.frame_idx))
        for name in _FLOAT_COLUMNS:
            v = getattr(self, name)
            if v is not None:
                set_(self, name, _float_column(v, name))
        for name in _OBJECT_COLUMNS:
            v = getattr(self, name)
            if v is not None:
                set_(self, name, _object_column(v))
        if self.H_img_to_world is not None:
            H = _float_column(self.H_img_to_world, "H_img_to_world", ndim=None)
            if H.size % 9 != 0 or (H.ndim != 3 and H.ndim != 2):
                raise ParamError(
                    f"frames: expected 'H_img_to_world' of shape (N, 3, 3) or (N, 9), got {H.shape}"
                )
            set_(self, "H_img_to_world", H.reshape(-1, 3, 3))
        lengths = {name: len(v) for name, v in self.columns().items()}
        if len(set(lengths.values())) > 1:
            raise ParamError(f"frames: expected columns of one length, got {lengths}")
        if len(np.unique(self.frame_idx)) != len(self.frame_idx):
            raise ParamError("frames: expected unique 'frame_idx' values, got repeats")

    def __len__(self) -> int:
        return len(self.frame_idx)

    def columns(self) -> dict[str, npt.NDArray[Any]]:
        """The present columns by name (absent optional columns left out)."""
        return {
            f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None
        }

    @classmethod
    def from_frames(cls, frames: Sequence[FramePose], intr: Intrinsics) -> FramesTable:
        """The table of an aligner's frames; footprints from each pose through ``intr``."""
        n = len(frames)
        pose_cols = {
            name: np.array(
                [getattr(f.pose, name) if f.pose is not None else np.nan for f in frames],
                dtype=np.float64,
            )
            for name in ("x_m", "y_m", "h_m", "yaw_rad")
        }
        fps: list[Polygon | None] = []
        for f in frames:
            if f.pose is None:
                fps.append(None)
                continue
            try:
                fps.append(Camera(intr, f.pose).footprint(samples_per_side=1))
            except GeoError:
                fps.append(None)
        return cls(
            frame_idx=np.array([f.frame_idx for f in frames], dtype=np.int64),
            t=np.array([f.t for f in frames], dtype=np.float64),
            **pose_cols,
            H_img_to_world=(
                np.stack([f.H_img_to_world for f in frames]) if n else np.zeros((0, 3, 3))
            ),
            footprint=np.array(fps, dtype=object) if n else np.zeros(0, dtype=object),
            align_quality=np.array([f.quality for f in frames], dtype=np.float64),
            align_reason=np.array([f.reason for f in frames], dtype=object),
            method=np.array([f.method for f in frames], dtype=object),
        )

    def write_csv(self, path: str | Path) -> None:
        """Write ``frames.csv`` (:data:`CSV_HEADER`); absent values are NaN or empty.

        Written under a temporary name and renamed, so a failure never leaves half a file.
        """
        dest = Path(path)
        dest.parent.mkdir(parents=True, exist_ok=True)
        n = len(self)
        nan = np.full(n, np.nan)
        none = np.full(n, None, dtype=object)
        x_m, y_m, h_m, yaw, q = (
            nan if v is None else v
            for v in (self.x_m, self.y_m, self.h_m, self.yaw_rad, self.align_quality)
        )
        H = np.full((n, 9), np.nan) if self.H_img_to_world is None else self.H_img_to_world
        H = H.reshape(-1, 9)
        reason, method, foot = (
            none if v is None else v for v in (self.align_reason, self.method, self.footprint)
        )
        tmp = dest.with_name(f".{dest.name}.partial")
        try:
            with open(tmp, "w", newline="", encoding="utf-8") as f:
                w = csv.writer(f)
                w.writerow(CSV_HEADER)
                for k in range(n):
                    w.writerow(
                        [
                            int(self.frame_idx[k]),
                            f"{self.t[k]:.6f}",
                            *(f"{c[k]:.4f}" for c in (x_m, y_m, h_m)),
                            f"{yaw[k]:.6f}",
                            *(f"{v:.9g}" for v in H[k]),
                            f"{q[k]:.3f}",
                            "" if reason[k] is None else reason[k],
                            "" if method[k] is None else method[k],
                            footprint_wkt(foot[k]),
                        ]
                    )
            tmp.replace(dest)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise


def footprint_wkt(poly: Polygon | None) -> str:
    """WKT of a footprint ('' for none), for frames.csv."""
    return "" if poly is None else str(shapely.to_wkt(poly, rounding_precision=3))


def _int_column(v: Any) -> IntArray:
    a = np.asarray(v)
    if a.ndim != 1 or (a.size and (a.dtype.kind not in "iu")):
        raise ParamError(
            f"frames: column 'frame_idx' cannot be read as int64, got {a.dtype} of shape {a.shape}"
        )
    return a.astype(np.int64)


def _float_column(v: Any, name: str, ndim: int | None = 1) -> FloatArray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ParamError(f"frames: column {name!r} cannot be read as double: {e}") from e
    if ndim is not None and a.ndim != ndim:
        raise ParamError(f"frames: expected a 1-D column {name!r}, got shape {a.shape}")
    return a


def _object_column(v: Any) -> ObjectArray:
    a = np.empty(len(v), dtype=object)
    a[:] = list(v)
    return a
