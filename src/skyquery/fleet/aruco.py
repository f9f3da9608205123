"""Find the landing pad's ArUco marker in a downward frame and say where the pad is.

:func:`detect_marker` runs OpenCV's ArUco detector (``cv2.aruco``, sub-pixel corner
refinement) on one frame, keeps the pad's marker (a :class:`MarkerSpec`: dictionary, id and
printed side) and turns its centre into

* the pad's **horizontal offset in metres** from the point under the camera, both in the
  region frame (``east_m``, ``north_m``) and in the body frame (``forward_m``, ``right_m``,
  MAVLink's FRD x and y), from the camera intrinsics, the camera's attitude and the
  altitude: the ray through the centre is intersected with the ground plane ``alt_m``
  below;
* the **LANDING_TARGET** fields: ``angle_x_rad``/``angle_y_rad`` (the centre's angles from
  the optical axis, x right and y down in the image), ``size_x_rad``/``size_y_rad`` and the
  line-of-sight ``distance_m``;
* an independent range from the marker's size (``range_pnp_m``, OpenCV's IPPE square
  solver), which checks the altimeter.

The centre is the intersection of the marker's diagonals in undistorted coordinates: that is
the exact image of the square's centre under perspective, where the mean of the corners is
not. Pixel coordinates follow :mod:`skyquery.geo.camera` (continuous: a pixel's centre is at
``+0.5``), so the detector's corners are shifted by half a pixel on the way in.

The simulator's pad carries :data:`PAD_MARKER` (from :class:`skyquery.sim.world.World`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from skyquery.arrays import FloatArray, Image
from skyquery.errors import ParamError
from skyquery.geo.camera import Camera, Intrinsics, Pose
from skyquery.sim.world import World

#: OpenCV's predefined dictionaries by name.
_DICTIONARIES = {n: int(getattr(cv2.aruco, n)) for n in dir(cv2.aruco) if n.startswith("DICT_")}


@lru_cache(maxsize=16)
def _dictionary(dictionary: int) -> cv2.aruco.Dictionary:
    return cv2.aruco.getPredefinedDictionary(int(dictionary))


@lru_cache(maxsize=16)
def _detector(dictionary: int) -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    # Sub-pixel corners: the offset's accuracy at 10 m is a fraction of a pixel's 3 cm.
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    return cv2.aruco.ArucoDetector(_dictionary(dictionary), params)


@dataclass(frozen=True)
class MarkerSpec:
    """Which marker marks the pad.

    Parameters
    ----------
    dictionary : int
        An OpenCV predefined dictionary (``cv2.aruco.DICT_4X4_50``, ...).
    marker_id : int
        The marker's id in that dictionary.
    side_m : float
        The printed side of the marker's black square, in metres.
    """

    dictionary: int
    marker_id: int
    side_m: float

    def __post_init__(self) -> None:
        if self.dictionary not in _DICTIONARIES.values():
            raise ParamError(
                "expected an OpenCV ArUco dictionary constant (cv2.aruco.DICT_*), "
                f"got {self.dictionary!r}"
            )
        d = _dictionary(self.dictionary)
        n = int(d.bytesList.shape[0])
        if not (0 <= int(self.marker_id) < n):
            raise ParamError(
                f"marker_id must be in [0, {n}) for dictionary {self.dictionary}, "
                f"got {self.marker_id!r}"
            )
        if not (math.isfinite(self.side_m) and self.side_m > 0.0):
            raise ParamError(f"marker side_m must be > 0, got {self.side_m!r}")


#: The marker on the simulator's landing pad.
PAD_MARKER = MarkerSpec(World.aruco_dict, World.aruco_id, World.aruco_side_m)


@dataclass(frozen=True)
class MarkerFix:
    """Where the pad's marker is, seen in one frame.

    Attributes
    ----------
    marker_id : int
        The detected id.
    corners_px : (4, 2) array
        The corners (top-left, top-right, bottom-right, bottom-left of the printed
        marker), observed pixels in the continuous convention.
    east_m, north_m : float
        The pad's centre relative to the point on the ground under the camera, in the
        region frame (x east, y north).
    forward_m, right_m : float
        The same offset in the body frame (MAVLink FRD x and y).
    angle_x_rad, angle_y_rad : float
        LANDING_TARGET angles of the centre from the optical axis (x right, y down).
    size_x_rad, size_y_rad : float
        LANDING_TARGET angular size of the marker.
    distance_m : float
        Line-of-sight distance to the centre for the given altitude.
    range_pnp_m : float
        Distance to the centre from the marker's size alone (NaN if the solver failed).
    """

    marker_id: int
    corners_px: FloatArray
    east_m: float
    north_m: float
    forward_m: float
    right_m: float
    angle_x_rad: float
    angle_y_rad: float
    size_x_rad: float
    size_y_rad: float
    distance_m: float
    range_pnp_m: float

    @property
    def offset_m(self) -> tuple[float, float]:
        """``(east_m, north_m)``: the pad relative to the camera's ground point."""
        return (self.east_m, self.north_m)

    @property
    def side_px(self) -> float:
        """The marker's mean side in pixels."""
        q = self.corners_px
        return float(np.mean(np.linalg.norm(q - np.roll(q, 1, axis=0), axis=1)))


def detect_marker(
    image_bgr: Image,
    camera: Camera | Intrinsics,
    alt_m: float,
    marker: MarkerSpec = PAD_MARKER,
) -> MarkerFix | None:
    """Find ``marker`` in a downward frame and locate the pad relative to the camera.

    Parameters
    ----------
    image_bgr : (H, W, 3) or (H, W) uint8 array
        The frame (OpenCV's BGR order, or grey).
    camera : Camera or Intrinsics
        The camera. A :class:`~skyquery.geo.camera.Camera` gives the heading and the
        tilt (its pose's height is ignored: ``alt_m`` is used); bare intrinsics mean a
        nadir camera heading north, so that east is image right.
    alt_m : float
        The camera's height above the pad.
    marker : MarkerSpec
        The pad's marker; the simulator's by default.

    Returns
    -------
    MarkerFix or None
        None when the marker is not in the frame (or not whole).

    Raises
    ------
    ParamError
        The frame is not an 8-bit image of the camera's size, or ``alt_m`` is not > 0.

    Examples
    --------
    >>> import numpy as np
    >>> cam = Intrinsics.from_fov(640, 480, 90.0)
    >>> detect_marker(np.full((480, 640, 3), 128, np.uint8), cam, 10.0) is None
    True
    """
    intr = camera.intrinsics if isinstance(camera, Camera) else camera
    img = np.asarray(image_bgr)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise ParamError(
            "detect_marker expects an 8-bit (H, W, 3) BGR or (H, W) grey frame, "
            f"got dtype {img.dtype} and shape {img.shape}"
        )
    if img.shape[:2] != (intr.height_px, intr.width_px):
        raise ParamError(
            f"detect_marker expects a {intr.width_px}x{intr.height_px} frame for this camera, "
            f"got {img.shape[1]}x{img.shape[0]}"
        )
    if not (math.isfinite(alt_m) and alt_m > 0.0):
        raise ParamError(f"detect_marker expects an altitude alt_m > 0, got {alt_m!r}")
    grey = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    corners, ids, _ = _detector(marker.dictionary).detectMarkers(grey)
    if ids is None:
        return None
    ids_flat = ids.ravel()
    mine = [
        c.reshape(4, 2)
        for c, i in zip(corners, ids_flat, strict=True)
        if int(i) == marker.marker_id
    ]
    if not mine:
        return None
    # Two copies of the pad's id would be a misprint or a reflection: keep the largest.
    cv_corners = max(mine, key=lambda c: float(cv2.contourArea(c.astype(np.float32))))
    corners_px = cv_corners.astype(np.float64) + 0.5
    return _fix(corners_px, intr, _attitude(camera), alt_m, marker)


def _attitude(camera: Camera | Intrinsics) -> tuple[float, float, float]:
    if isinstance(camera, Camera):
        p = camera.pose
        return p.yaw_rad, p.pitch_rad, p.roll_rad
    return math.pi / 2, 0.0, 0.0


def _fix(
    corners_px: FloatArray,
    intr: Intrinsics,
    attitude: tuple[float, float, float],
    alt_m: float,
    marker: MarkerSpec,
) -> MarkerFix:
    yaw, pitch, roll = attitude
    n = intr.pixel_to_normalized(corners_px)
    centre = _diagonal_intersection(n)
    R = Pose(0.0, 0.0, alt_m, yaw, pitch, roll).R_cam_to_world()
    ray = R @ np.array([centre[0], centre[1], 1.0])
    if not ray[2] < -1e-9:
        raise ParamError(f"the marker's ray does not reach the ground (attitude {attitude})")
    t = -alt_m / ray[2]
    east, north = float(t * ray[0]), float(t * ray[1])
    cy, sy = math.cos(yaw), math.sin(yaw)
    ang = np.arctan(n)
    size_x = float(ang[:, 0].max() - ang[:, 0].min())
    size_y = float(ang[:, 1].max() - ang[:, 1].min())
    return MarkerFix(
        marker_id=marker.marker_id,
        corners_px=corners_px,
        east_m=east,
        north_m=north,
        forward_m=east * cy + north * sy,
        right_m=east * sy - north * cy,
        angle_x_rad=float(math.atan(centre[0])),
        angle_y_rad=float(math.atan(centre[1])),
        size_x_rad=size_x,
        size_y_rad=size_y,
        distance_m=float(t * np.linalg.norm(ray)),
        range_pnp_m=_range_pnp(n, marker.side_m),
    )


def _diagonal_intersection(q: FloatArray) -> FloatArray:
    """Where the diagonals q0-q2 and q1-q3 of a quadrilateral cross."""
    h = np.column_stack([q, np.ones(4)])
    p = np.cross(np.cross(h[0], h[2]), np.cross(h[1], h[3]))
    if abs(p[2]) < 1e-15:  # degenerate: parallel diagonals, fall back to the mean
        return np.asarray(q.mean(axis=0), dtype=np.float64)
    return np.asarray(p[:2] / p[2], dtype=np.float64)


def _range_pnp(corners_n: FloatArray, side_m: float) -> float:
    s = side_m / 2.0
    obj = np.array([[-s, s, 0.0], [s, s, 0.0], [s, -s, 0.0], [-s, -s, 0.0]])
    ok, _, tvec = cv2.solvePnP(
        obj,
        corners_n.reshape(4, 1, 2),
        np.eye(3),
        None,
        flags=cv2.SOLVEPNP_IPPE_SQUARE,
    )
    return float(np.linalg.norm(tvec)) if ok else math.nan
