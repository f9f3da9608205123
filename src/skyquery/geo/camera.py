"""The camera model: intrinsics, the drone's pose, and pixel <-> ground geometry.

Conventions
-----------
* Pixel coordinates ``(u, v)`` are continuous: the top-left corner of the image
  is ``(0, 0)``, the bottom-right corner ``(width, height)``, and the centre of
  the top-left pixel ``(0.5, 0.5)``. So a camera built from a field of view has
  its principal point at exactly ``(W/2, H/2)``.
* The camera frame is OpenCV's: x right, y down, z along the optical axis.
* The world is the region frame: x east, y north, z up, metres; the ground is
  the plane z = 0.
* A pose's ``yaw_rad`` is the drone's heading, counter-clockwise from east. The
  top of the image looks along the heading, so a drone heading north (DJI yaw
  0 deg) sees north at the top and east on the right.
* ``pitch_rad = roll_rad = 0`` is nadir. Positive pitch tilts the optical axis
  forward (towards the top of the image); positive roll tilts it to the right.

Distortion (OpenCV's k1, k2, p1, p2, k3) applies between the ideal pinhole
pixel and the observed pixel; :class:`Camera` handles it in both directions.
The flat-ground homography :meth:`Camera.H_img_to_world` maps *undistorted*
pixels, which are the observed pixels when the distortion is zero.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from shapely.geometry import Polygon

from skyquery.arrays import FloatArray
from skyquery.errors import GeoError


def _zeros5() -> FloatArray:
    return np.zeros(5, dtype=np.float64)


#: The horizontal field of view of the paper's camera (degrees), and the one a camera gets
#: when nothing says otherwise (a bare video at ingest, the simulator's default camera).
DEFAULT_FOV_X_DEG = 63.0


@dataclass(frozen=True, eq=False)
class Intrinsics:
    """A pinhole camera with optional OpenCV distortion.

    Parameters
    ----------
    width_px, height_px : int
        Image size.
    K : (3, 3) array
        Camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` in this module's
        continuous pixel convention.
    dist : (5,) array
        OpenCV distortion ``k1, k2, p1, p2, k3``; zeros for an ideal lens.

    Examples
    --------
    >>> cam = Intrinsics.from_fov(1920, 1080, fov_x_deg=63.0)
    >>> round(cam.fov_x_deg, 6)
    63.0
    """

    width_px: int
    height_px: int
    K: FloatArray
    dist: FloatArray = field(default_factory=_zeros5)

    def __post_init__(self) -> None:
        if int(self.width_px) <= 0 or int(self.height_px) <= 0:
            raise GeoError(f"image size must be positive, got {self.width_px}x{self.height_px} px")
        K = np.asarray(self.K, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise GeoError(f"camera matrix K must be a finite 3x3 matrix, got shape {K.shape}")
        if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[2, 2] - 1.0) > 1e-9:
            raise GeoError(
                f"camera matrix K needs fx, fy > 0 and K[2,2] = 1, got fx={K[0, 0]}, "
                f"fy={K[1, 1]}, K[2,2]={K[2, 2]}"
            )
        dist = np.zeros(5, dtype=np.float64)
        d_in = np.asarray(self.dist, dtype=np.float64).ravel()
        if d_in.size > 5 or not np.all(np.isfinite(d_in)):
            raise GeoError(f"distortion must be up to 5 finite numbers, got {d_in.tolist()}")
        dist[: d_in.size] = d_in
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "width_px", int(self.width_px))
        object.__setattr__(self, "height_px", int(self.height_px))

    # ----- constructors -------------------------------------------------------------
    @classmethod
    def from_fov(cls, width_px: int, height_px: int, fov_x_deg: float) -> Intrinsics:
        """An ideal camera with square pixels and a horizontal field of view."""
        if not (0.0 < float(fov_x_deg) < 180.0):
            raise GeoError(f"fov_x_deg must be in (0, 180), got {fov_x_deg!r}")
        fx = (width_px / 2.0) / math.tan(math.radians(fov_x_deg) / 2.0)
        K = np.array([[fx, 0.0, width_px / 2.0], [0.0, fx, height_px / 2.0], [0.0, 0.0, 1.0]])
        return cls(width_px, height_px, K)

    @classmethod
    def from_opencv_yaml(cls, path: str | Path) -> Intrinsics:
        """Read an OpenCV calibration file (``camera_matrix``, ``distortion_coefficients``).

        OpenCV calibrations put pixel centres on integer coordinates, so the
        principal point is shifted by half a pixel into this module's
        continuous convention.
        """
        p = Path(path)
        if not p.is_file():
            raise GeoError(f"calibration file {p} does not exist")
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
        try:
            if not fs.isOpened():
                raise GeoError(f"calibration file {p} is not an OpenCV YAML/XML file")
            K = fs.getNode("camera_matrix").mat()
            dist = fs.getNode("distortion_coefficients").mat()
            w = fs.getNode("image_width").real()
            h = fs.getNode("image_height").real()
        finally:
            fs.release()
        if K is None:
            raise GeoError(f"calibration file {p}: expected a 'camera_matrix', found none")
        if not w or not h:
            raise GeoError(
                f"calibration file {p}: expected 'image_width' and 'image_height', found none"
            )
        K_px: FloatArray = np.array(K, dtype=np.float64)
        K_px[0, 2] += 0.5
        K_px[1, 2] += 0.5
        d: FloatArray = np.zeros(5, dtype=np.float64)
        if dist is not None:
            d = np.asarray(dist, dtype=np.float64).ravel()[:5]
        return cls(int(w), int(h), K_px, d)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Intrinsics:
        """Read the ``camera`` object of flight.json: a field of view or ``K``."""
        try:
            w, h = int(d["width"]), int(d["height"])
        except (KeyError, TypeError, ValueError) as e:
            raise GeoError(f"camera needs integer 'width' and 'height', got {dict(d)!r}") from e
        if "K" in d:
            return cls(w, h, np.asarray(d["K"], dtype=np.float64), np.asarray(d.get("dist", [])))
        if "fov_x_deg" in d:
            return cls.from_fov(w, h, float(d["fov_x_deg"]))
        raise GeoError(f"camera needs 'fov_x_deg' or 'K', got keys {sorted(d)}")

    def to_dict(self) -> dict[str, Any]:
        """The ``camera`` object of flight.json (``fov_x_deg`` when the camera is ideal)."""
        if self.is_ideal:
            return {"width": self.width_px, "height": self.height_px, "fov_x_deg": self.fov_x_deg}
        return {
            "width": self.width_px,
            "height": self.height_px,
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
        }

    # ----- properties ---------------------------------------------------------------
    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def fov_x_deg(self) -> float:
        """Horizontal field of view about the image centre."""
        return math.degrees(2.0 * math.atan((self.width_px / 2.0) / self.fx))

    @property
    def fov_y_deg(self) -> float:
        """Vertical field of view about the image centre."""
        return math.degrees(2.0 * math.atan((self.height_px / 2.0) / self.fy))

    @property
    def is_ideal(self) -> bool:
        """True for square pixels, a centred principal point and no distortion."""
        return bool(
            abs(self.fx - self.fy) < 1e-9
            and abs(self.cx - self.width_px / 2.0) < 1e-9
            and abs(self.cy - self.height_px / 2.0) < 1e-9
            and abs(self.K[0, 1]) < 1e-12
            and not np.any(self.dist)
        )

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.dist))

    def scaled(self, scale: float) -> Intrinsics:
        """The same lens at another processing resolution (``scale`` times the size)."""
        if not scale > 0:
            raise GeoError(f"scale must be > 0, got {scale!r}")
        S = np.diag([scale, scale, 1.0])
        return Intrinsics(
            round(self.width_px * scale), round(self.height_px * scale), S @ self.K, self.dist
        )

    # ----- pixel <-> normalised ray ---------------------------------------------------
    def pixel_to_normalized(self, uv_px: npt.ArrayLike) -> FloatArray:
        """Observed pixels (N, 2) to normalised image coordinates (x/z, y/z), undistorting."""
        uv = _as_points(uv_px)
        if not self.has_distortion:
            xn = (uv[:, 0] - self.cx - self.K[0, 1] * (uv[:, 1] - self.cy) / self.fy) / self.fx
            yn = (uv[:, 1] - self.cy) / self.fy
            return np.stack([xn, yn], axis=1)
        # Invert the distortion by fixed-point iteration (as OpenCV does), but
        # to convergence: OpenCV's default 5 steps leave ~1e-3 px errors.
        yd = (uv[:, 1] - self.cy) / self.fy
        xd = (uv[:, 0] - self.cx - self.K[0, 1] * yd) / self.fx
        x, y = xd.copy(), yd.copy()
        k1, k2, p1, p2, k3 = self.dist
        for _ in range(100):
            r2 = x * x + y * y
            radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
            dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            x_new = (xd - dx) / radial
            y_new = (yd - dy) / radial
            step = float(np.max(np.abs(x_new - x) + np.abs(y_new - y), initial=0.0))
            x, y = x_new, y_new
            if step < 1e-15:
                break
        return np.stack([x, y], axis=1)

    def normalized_to_pixel(self, xy_n: npt.ArrayLike) -> FloatArray:
        """Normalised image coordinates (N, 2) to observed pixels, distorting."""
        xy = _as_points(xy_n)
        if self.has_distortion:
            x, y = xy[:, 0], xy[:, 1]
            k1, k2, p1, p2, k3 = self.dist
            r2 = x * x + y * y
            radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
            xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            xy = np.stack([xd, yd], axis=1)
        u = self.fx * xy[:, 0] + self.K[0, 1] * xy[:, 1] + self.cx
        v = self.fy * xy[:, 1] + self.cy
        return np.stack([u, v], axis=1)

    def pixel_angles(self, uv_px: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The paper's camera angles (theta_x, theta_y) of pixels, in radians.

        For an ideal camera this is the paper's formula
        ``theta_x = arctan(x * tan(fov_x / 2) / (W / 2))`` with ``x`` the offset
        from the image centre (and likewise for y, positive downwards).
        """
        xy = self.pixel_to_normalized(uv_px)
        return np.arctan(xy[:, 0]), np.arctan(xy[:, 1])


@dataclass(frozen=True)
class Pose:
    """Where the camera is and where it looks.

    Parameters
    ----------
    x_m, y_m : float
        Position in the region frame (east, north).
    h_m : float
        Height above the ground plane (> 0).
    yaw_rad : float
        Heading, counter-clockwise from east; the top of the image looks along it.
    pitch_rad, roll_rad : float
        Tilt from nadir: positive pitch looks forward, positive roll to the right.
    """

    x_m: float
    y_m: float
    h_m: float
    yaw_rad: float
    pitch_rad: float = 0.0
    roll_rad: float = 0.0

    def __post_init__(self) -> None:
        vals = (self.x_m, self.y_m, self.h_m, self.yaw_rad, self.pitch_rad, self.roll_rad)
        if not all(math.isfinite(float(v)) for v in vals):
            raise GeoError(f"pose values must be finite, got {self!r}")
        if self.h_m <= 0:
            raise GeoError(f"pose height must be above the ground (h_m > 0), got {self.h_m}")

    @property
    def center_m(self) -> FloatArray:
        return np.array([self.x_m, self.y_m, self.h_m], dtype=np.float64)

    def R_cam_to_world(self) -> FloatArray:
        """Rotation whose columns are the camera's x, y, z axes in world coordinates."""
        a = self.yaw_rad
        ca, sa = math.cos(a), math.sin(a)
        # Nadir: z looks down, y (image down) points away from the heading.
        R_nadir = np.array([[sa, -ca, 0.0], [-ca, -sa, 0.0], [0.0, 0.0, -1.0]])
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        cr, sr = math.cos(self.roll_rad), math.sin(self.roll_rad)
        Rx = np.array([[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]])
        Ry = np.array([[cr, 0.0, sr], [0.0, 1.0, 0.0], [-sr, 0.0, cr]])
        return np.asarray(R_nadir @ Rx @ Ry, dtype=np.float64)


@dataclass(frozen=True)
class Camera:
    """A camera with a pose: projects pixels to the ground plane and back.

    Examples
    --------
    >>> cam = Camera(Intrinsics.from_fov(1920, 1080, 63.0), Pose(0.0, 0.0, 60.0, math.pi / 2))
    >>> fp = cam.footprint()
    >>> round(fp.bounds[2] - fp.bounds[0], 1)  # ground width in metres, heading north
    73.5
    """

    intrinsics: Intrinsics
    pose: Pose

    def pixel_rays_world(self, uv_px: npt.ArrayLike) -> FloatArray:
        """Unit-free ray directions (N, 3) in world coordinates through observed pixels."""
        xy = self.intrinsics.pixel_to_normalized(uv_px)
        rays_cam = np.column_stack([xy, np.ones(len(xy))])
        return np.asarray(rays_cam @ self.pose.R_cam_to_world().T, dtype=np.float64)

    def pixel_to_ground(self, uv_px: npt.ArrayLike) -> FloatArray:
        """Intersect pixel rays with the ground plane; (N, 2) world metres.

        Pixels whose ray does not reach the ground (at or above the horizon)
        give NaN.
        """
        d = self.pixel_rays_world(uv_px)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(d[:, 2] < -1e-12, -self.pose.h_m / d[:, 2], np.nan)
        c = self.pose.center_m
        return np.column_stack([c[0] + t * d[:, 0], c[1] + t * d[:, 1]])

    def world_to_pixel(self, xyz_m: npt.ArrayLike) -> FloatArray:
        """Project world points (N, 3) to observed pixels; points behind give NaN."""
        P = np.asarray(xyz_m, dtype=np.float64).reshape(-1, 3)
        p_cam = (P - self.pose.center_m) @ self.pose.R_cam_to_world()
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(p_cam[:, 2] > 1e-12, p_cam[:, 2], np.nan)
            xy = p_cam[:, :2] / z[:, None]
        return self.intrinsics.normalized_to_pixel(xy)

    def ground_to_pixel(self, xy_m: npt.ArrayLike) -> FloatArray:
        """Project ground points (N, 2) to observed pixels."""
        xy = _as_points(xy_m)
        return self.world_to_pixel(np.column_stack([xy, np.zeros(len(xy))]))

    def H_world_to_img(self) -> FloatArray:
        """Homography from ground (x, y, 1) to undistorted pixels (u, v, 1)."""
        R = self.pose.R_cam_to_world()
        c = self.pose.center_m
        M = np.array([[1.0, 0.0, -c[0]], [0.0, 1.0, -c[1]], [0.0, 0.0, -c[2]]])
        H = self.intrinsics.K @ R.T @ M
        return np.asarray(H / H[2, 2], dtype=np.float64)

    def H_img_to_world(self) -> FloatArray:
        """Homography from undistorted pixels to ground metres, normalised so H[2, 2] = 1."""
        H = np.linalg.inv(self.H_world_to_img())
        return np.asarray(H / H[2, 2], dtype=np.float64)

    def footprint(self, samples_per_side: int = 8) -> Polygon:
        """The ground polygon the image covers (world metres).

        The image border is sampled so that lens distortion bends the edges as
        it should. A border that reaches the horizon raises :class:`GeoError`.
        """
        uv = image_border_px(self.intrinsics.width_px, self.intrinsics.height_px, samples_per_side)
        g = self.pixel_to_ground(uv)
        if not np.all(np.isfinite(g)):
            raise GeoError(
                "the camera's view reaches the horizon, so its ground footprint is unbounded "
                f"(pitch={math.degrees(self.pose.pitch_rad):.1f} deg, "
                f"roll={math.degrees(self.pose.roll_rad):.1f} deg)"
            )
        return Polygon(g)

    def ground_sample_distance_m(self) -> float:
        """Metres on the ground per pixel at the image centre."""
        c = np.array([[self.intrinsics.cx, self.intrinsics.cy]])
        g = self.pixel_to_ground(np.vstack([c, c + [[1.0, 0.0]]]))
        return float(np.hypot(*(g[1] - g[0])))


def image_border_px(width_px: int, height_px: int, samples_per_side: int = 8) -> FloatArray:
    """Points along the image border, clockwise from the top-left corner."""
    n = max(int(samples_per_side), 1)
    s = np.linspace(0.0, 1.0, n, endpoint=False)
    W, H = float(width_px), float(height_px)
    top = np.column_stack([s * W, np.zeros(n)])
    right = np.column_stack([np.full(n, W), s * H])
    bottom = np.column_stack([W - s * W, np.full(n, H)])
    left = np.column_stack([np.zeros(n), H - s * H])
    return np.vstack([top, right, bottom, left])


def _as_points(a: npt.ArrayLike) -> FloatArray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == 2:
        arr = arr.reshape(1, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise GeoError(f"expected points of shape (N, 2), got {arr.shape}")
    return arr
