"""What the photo alignment and its bundle adjustment share: the photo set, its pair matches,
the settings, and the flat-ground ray model with its radial undistortion.

:mod:`skyquery.align.photos` (loading, matching, headings, the whole alignment) and
:mod:`skyquery.align.photo_ba` (landmarks and the joint refinement) both import this.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skyquery.arrays import FloatArray, Image, IndexArray
from skyquery.errors import ParamError
from skyquery.geo.camera import Intrinsics
from skyquery.geo.crs import Region


@dataclass(frozen=True)
class PhotoAlignParams:
    """Settings of :func:`align_photos`.

    Parameters
    ----------
    scale : float
        Processing scale: photos are decoded at this share of their size.
    sift_features : int
        Keypoints kept per photo.
    ratio : float
        Lowe ratio test of the pair matching.
    ransac_px : float
        RANSAC threshold of a pair's homography, in processing-scale pixels.
    min_inliers : int
        Fewest homography inliers for a pair to count as overlapping.
    overlap_frac : float
        Pairs are matched when their GPS distance is below this share of the footprint's
        longer side (at the nominal camera and the EXIF height).
    gps_sigma_m, height_sigma_m : float
        Standard deviations of the GPS position and EXIF height priors.
    pixel_sigma_px : float
        Standard deviation of a keypoint, in processing-scale pixels.
    huber_sigmas : float
        Residuals beyond this many standard deviations count linearly (Huber loss).
    fit_distortion : bool
        Solve two radial distortion terms shared by all photos.
    max_track_dev_deg : float
        The track heading (flipped by 180 degrees where the images say so) is used as the
        starting heading when it is within this of the image heading; otherwise the image
        heading is (the camera is not aligned with the flight line).
    gcp_sigma_px : float
        Standard deviation of a ground control point's marked pixel, in full-resolution
        pixels: the weight of the control points in the joint refinement.
    """

    scale: float = 0.25
    sift_features: int = 2000
    ratio: float = 0.8
    ransac_px: float = 3.0
    min_inliers: int = 25
    overlap_frac: float = 0.8
    gps_sigma_m: float = 3.0
    height_sigma_m: float = 5.0
    pixel_sigma_px: float = 1.0
    huber_sigmas: float = 3.0
    fit_distortion: bool = True
    max_track_dev_deg: float = 30.0
    gcp_sigma_px: float = 1.0

    def __post_init__(self) -> None:
        for name in (
            "scale",
            "ransac_px",
            "overlap_frac",
            "gps_sigma_m",
            "height_sigma_m",
            "pixel_sigma_px",
            "huber_sigmas",
            "max_track_dev_deg",
            "gcp_sigma_px",
        ):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ParamError(f"PhotoAlignParams.{name} must be a finite number > 0, got {v!r}")
        if self.scale > 1.0:
            raise ParamError(f"PhotoAlignParams.scale must be in (0, 1], got {self.scale!r}")
        if not (0.0 < self.ratio < 1.0):
            raise ParamError(f"PhotoAlignParams.ratio must be in (0, 1), got {self.ratio!r}")
        for name in ("sift_features", "min_inliers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 4:
                raise ParamError(f"PhotoAlignParams.{name} must be an integer >= 4, got {v!r}")


@dataclass(frozen=True, eq=False)
class PhotoSet:
    """Photos decoded at the processing scale, with their GPS in a region frame.

    Parameters
    ----------
    root : Path
        The folder.
    files : tuple of str
        File names, in time order.
    region : Region
        Anchored at the mean GPS position.
    t : (N,) array
        Unix seconds.
    gps_xy_m : (N, 2) array
        GPS positions in the region frame.
    alt_m : (N,) array
        EXIF heights above take-off.
    intrinsics : Intrinsics
        The nominal full-resolution camera (no distortion).
    images : list of (h, w, 3) or (h, w) uint8
        BGR (or grayscale) photos at the processing scale.
    scale_xy : (2,) array
        Processing-scale size over full size, per axis.
    """

    root: Path
    files: tuple[str, ...]
    region: Region
    t: FloatArray
    gps_xy_m: FloatArray
    alt_m: FloatArray
    intrinsics: Intrinsics
    images: list[Image]
    scale_xy: FloatArray

    def __len__(self) -> int:
        return len(self.files)

    def to_full_px(self, uv_proc_px: FloatArray) -> FloatArray:
        """Processing-scale pixels to full-resolution pixels."""
        return np.asarray(uv_proc_px / self.scale_xy, dtype=np.float64)


@dataclass(frozen=True)
class PairMatches:
    """The RANSAC-inlier matches of two overlapping photos ``i < j``.

    ``uv_i_px``/``uv_j_px`` are full-resolution pixels (N, 2); ``kp_i``/``kp_j`` the
    keypoint indices; ``H_i_to_j`` the RANSAC homography between their full-resolution
    pixels; ``rot_rad`` the rotation from photo ``i``'s image to photo ``j``'s
    (``yaw_i - yaw_j``, counter-clockwise with the image's y axis pointing up).
    """

    i: int
    j: int
    kp_i: IndexArray
    kp_j: IndexArray
    uv_i_px: FloatArray
    uv_j_px: FloatArray
    H_i_to_j: FloatArray
    rot_rad: float

    def __len__(self) -> int:
        return len(self.kp_i)


def undistort_terms(xd: FloatArray, yd: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(r^2, r^4)`` of distorted normalised coordinates, the terms of the undistortion."""
    r2 = xd * xd + yd * yd
    return r2, r2 * r2


def ground_xy(pose: FloatArray, xu: FloatArray, yu: FloatArray) -> FloatArray:
    """Ground points (N, 2) of undistorted normalised rays under nadir poses ``(x, y, h, yaw)``."""
    s, c = np.sin(pose[:, 3]), np.cos(pose[:, 3])
    h = pose[:, 2]
    return np.column_stack(
        [pose[:, 0] + h * (s * xu - c * yu), pose[:, 1] + h * (-c * xu - s * yu)]
    )


def distortion_to_opencv(k_undist: FloatArray, r_max: float) -> FloatArray:
    """OpenCV's forward ``(k1, k2, p1, p2, k3)`` that inverts an undistortion ``(k1, k2)``.

    The undistortion ``xu = xd (1 + k1 rd^2 + k2 rd^4)`` is sampled out to ``r_max``
    (normalised) and the forward model ``xd = xu (1 + d1 ru^2 + d2 ru^4 + d3 ru^6)``
    fitted to it by least squares.
    """
    rd = np.linspace(1e-3, r_max, 200)
    ru = rd * (1.0 + k_undist[0] * rd**2 + k_undist[1] * rd**4)
    A = np.column_stack([ru**2, ru**4, ru**6])
    d, *_ = np.linalg.lstsq(A, rd / ru - 1.0, rcond=None)
    return np.array([d[0], d[1], 0.0, 0.0, d[2]])
