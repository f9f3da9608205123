"""What every aligner takes and returns: telemetry fixes, frame poses, the Aligner protocol.

Frames arrive in order. For each one an aligner gets the frame's image and the telemetry
at its time (a :class:`TelemetryFix`, already in the region frame) and returns a
:class:`FramePose`: the pose, the flat-ground homography ``H_img_to_world`` for the
full-resolution image, the footprint, a quality score in [0, 1] and the reason for it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from skyquery.arrays import FloatArray, Image
from skyquery.flight.interp import interpolate
from skyquery.flight.model import Telemetry
from skyquery.geo.camera import Camera, Intrinsics, Pose
from skyquery.geo.crs import Region

#: Reason of a frame aligned as intended.
REASON_OK = "ok"


@dataclass(frozen=True)
class TelemetryFix:
    """The drone's reported state at one frame's time, in the region frame.

    Parameters
    ----------
    t : float
        Unix seconds.
    x_m, y_m : float
        GPS position (NaN when unknown).
    h_m : float
        Height above the take-off ground (NaN when unknown).
    yaw_rad : float
        Compass heading, CCW from east (NaN when the telemetry has none).
    gap_s : float
        Spacing of the telemetry samples around ``t`` (large values mean a gap).
    """

    t: float
    x_m: float
    y_m: float
    h_m: float
    yaw_rad: float
    gap_s: float = 0.0


@dataclass(frozen=True)
class FramePose:
    """One aligned frame.

    Parameters
    ----------
    frame_idx : int
        Index of the frame in the video.
    t : float
        Unix seconds.
    pose : Pose or None
        The estimated camera pose (None only when nothing at all is known).
    H_img_to_world : (3, 3) array
        Full-resolution undistorted pixels to ground metres (NaN when ``pose`` is None).
    quality : float
        0 (a guess) to 1 (many consistent image matches).
    reason : str
        ``"ok"``, or why the frame fell back (e.g. ``"textureless frame; direct pose"``).
    method : str
        The aligner's name.
    n_inliers : int
        Image matches that support the pose (0 for telemetry-only poses).
    """

    frame_idx: int
    t: float
    pose: Pose | None
    H_img_to_world: FloatArray
    quality: float
    reason: str
    method: str
    n_inliers: int = 0


class Aligner(Protocol):
    """A streaming frame aligner: frames are pushed in order, one pose comes back per frame."""

    name: str

    def push(
        self, frame_idx: int, t: float, image: Image | None, fix: TelemetryFix
    ) -> FramePose: ...

    def close(self) -> None: ...


def fixes_for_frames(tel: Telemetry, region: Region, t_s: npt.ArrayLike) -> list[TelemetryFix]:
    """Telemetry interpolated at frame times, in the region frame (vectorised).

    Times outside the telemetry's span get the nearest end sample with a ``gap_s`` as
    large as the distance to it, so the aligner reports them as a telemetry gap.
    """
    q = np.asarray(t_s, dtype=np.float64)
    t0, t1 = tel.span_s
    it = interpolate(tel, q, extrapolate_s=1e12)
    x, y = region.to_local(it.lon, it.lat)
    yaw = it.yaw_rad()
    if len(tel) > 1:
        j = np.clip(np.searchsorted(tel.t, q, side="right"), 1, len(tel) - 1)
        gap = tel.t[j] - tel.t[j - 1]
    else:
        gap = np.zeros(len(q))
    gap = np.maximum(gap, np.maximum(t0 - q, q - t1))
    return [
        TelemetryFix(
            float(q[k]), float(x[k]), float(y[k]), float(it.alt_m[k]), float(yaw[k]), float(gap[k])
        )
        for k in range(len(q))
    ]


def pose_homography(intr: Intrinsics, pose: Pose | None) -> FloatArray:
    """``H_img_to_world`` of a pose for full-resolution pixels (NaN for no pose)."""
    if pose is None:
        return np.full((3, 3), np.nan)
    return Camera(intr, pose).H_img_to_world()
