"""The baselines behind the :class:`~skyquery.align.types.Aligner` interface.

* :class:`DirectGeoRef` (direct geo-referencing, Eugster & Nebiker 2007): the pose is the
  GPS position, barometric height and compass heading, camera at nadir.
* :class:`OrthoimageSIFT` (Ibrahim et al. 2010): SIFT matches of each frame against an
  orthoimage of the region, then a RANSAC homography from the frame to the ground. The
  orthoimage's keypoints are computed once when the aligner is built; as in the paper that
  cost is left out of the per-frame time.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from skyquery.align.keypoints import SiftExtractor, prepare
from skyquery.align.metrics import apply_h
from skyquery.align.params import AlignParams
from skyquery.align.prior import Prior, PriorTracker
from skyquery.align.types import REASON_OK, FramePose, Image, TelemetryFix, pose_homography
from skyquery.arrays import FloatArray
from skyquery.errors import ParamError
from skyquery.geo.camera import Camera, Intrinsics, Pose

#: Quality of a clean telemetry-only pose, and of one built on faulty telemetry.
DIRECT_QUALITY = 0.3
FALLBACK_QUALITY = 0.1


def fallback_pose(
    intr: Intrinsics,
    frame_idx: int,
    t: float,
    prior: Prior,
    method: str,
    extra: tuple[str, ...] = (),
) -> FramePose:
    """The telemetry pose of a frame, with a low quality and the reasons."""
    problems = (*extra, *prior.problems)
    if prior.pose is None:
        return FramePose(
            frame_idx,
            t,
            None,
            pose_homography(intr, None),
            0.0,
            "; ".join(problems) or "no pose",
            method,
        )
    q = DIRECT_QUALITY if not problems else FALLBACK_QUALITY
    reason = "; ".join(problems) + "; telemetry pose" if problems else "telemetry pose"
    return FramePose(frame_idx, t, prior.pose, pose_homography(intr, prior.pose), q, reason, method)


class DirectGeoRef:
    """The pose straight from GPS, altitude and heading (nadir camera).

    Examples
    --------
    >>> from skyquery.align.types import TelemetryFix
    >>> a = DirectGeoRef(Intrinsics.from_fov(640, 360, 63.0))
    >>> fp = a.push(0, 0.0, None, TelemetryFix(0.0, 5.0, 2.0, 60.0, 0.0))
    >>> (fp.pose.x_m, fp.pose.y_m, fp.reason)
    (5.0, 2.0, 'telemetry pose')
    """

    name = "direct"

    def __init__(self, intrinsics: Intrinsics, params: AlignParams | None = None) -> None:
        self.intrinsics = intrinsics
        self.params = params or AlignParams()
        self._prior = PriorTracker(self.params)

    def push(self, frame_idx: int, t: float, image: Image | None, fix: TelemetryFix) -> FramePose:
        """Align one frame (the image is not looked at)."""
        return fallback_pose(self.intrinsics, frame_idx, t, self._prior.update(fix), self.name)

    def close(self) -> None:
        """Nothing to flush."""


def pose_from_homography(intr: Intrinsics, H: FloatArray) -> Pose | None:
    """The nadir pose that a pixel-to-ground homography implies (None if degenerate)."""
    c = np.array([[intr.cx, intr.cy], [intr.cx, intr.cy - 1.0], [intr.cx + 1.0, intr.cy]])
    g = apply_h(H, c)
    if not np.all(np.isfinite(g)):
        return None
    up = g[1] - g[0]
    gsd = 0.5 * (float(np.hypot(*up)) + float(np.hypot(*(g[2] - g[0]))))
    h = gsd * intr.fx
    if not (math.isfinite(h) and 1.0 < h < 5000.0):
        return None
    return Pose(float(g[0, 0]), float(g[0, 1]), h, math.atan2(float(up[1]), float(up[0])))


class OrthoimageSIFT:
    """SIFT matching of each frame against an orthoimage, then a homography.

    Parameters
    ----------
    intrinsics : Intrinsics
        The full-resolution camera.
    ortho : (H, W, 3) or (H, W) uint8
        The orthoimage.
    H_world_to_ortho_px : (3, 3) array
        Ground metres to orthoimage pixels (continuous convention).
    params : AlignParams
        ``scale``, ``sift_features``, ``ortho_ratio``, ``ransac_thresh_m``, ``min_inliers``.
    search_margin_m : float
        Orthoimage keypoints within this distance of the prior footprint are candidates.
    """

    name = "ortho-sift"

    def __init__(
        self,
        intrinsics: Intrinsics,
        ortho: Image,
        H_world_to_ortho_px: FloatArray,
        params: AlignParams | None = None,
        search_margin_m: float = 15.0,
    ) -> None:
        self.intrinsics = intrinsics
        self.params = params or AlignParams()
        self.margin_m = float(search_margin_m)
        self._prior = PriorTracker(self.params)
        self._proc = intrinsics.scaled(self.params.scale)
        self._sift = SiftExtractor(self.params.sift_features)
        gray = prepare(ortho, 1.0)
        # The orthoimage gets many more features than a frame: it covers the whole region.
        n_ortho = max(
            self.params.sift_features
            * gray.size
            // max(self._proc.width_px * self._proc.height_px, 1),
            self.params.sift_features,
        )
        kps = SiftExtractor(int(n_ortho))(gray)
        if len(kps) < self.params.min_inliers:
            raise ParamError(
                f"the orthoimage needs at least {self.params.min_inliers} SIFT keypoints, "
                f"found {len(kps)}"
            )
        H = np.asarray(H_world_to_ortho_px, dtype=np.float64)
        self._ortho_xy_m = apply_h(np.asarray(np.linalg.inv(H), dtype=np.float64), kps.xy_px)
        self._ortho_desc = kps.desc
        self._matcher = cv2.BFMatcher(cv2.NORM_L2)
        S = np.diag([self.params.scale, self.params.scale, 1.0])
        self._full_to_proc = S

    def push(self, frame_idx: int, t: float, image: Image | None, fix: TelemetryFix) -> FramePose:
        """Align one frame against the orthoimage; fall back to telemetry on failure."""
        p = self.params
        prior = self._prior.update(fix)
        if image is None or prior.pose is None:
            return fallback_pose(
                self.intrinsics,
                frame_idx,
                t,
                prior,
                self.name,
                () if image is not None else ("no image",),
            )
        gray = prepare(image, p.scale)
        kps = self._sift(gray)
        if len(kps) < p.min_keypoints:
            return fallback_pose(
                self.intrinsics, frame_idx, t, prior, self.name, ("textureless frame",)
            )
        fp = Camera(self.intrinsics, prior.pose).footprint(samples_per_side=1).bounds
        m = self.margin_m
        sel = np.flatnonzero(
            (self._ortho_xy_m[:, 0] > fp[0] - m)
            & (self._ortho_xy_m[:, 0] < fp[2] + m)
            & (self._ortho_xy_m[:, 1] > fp[1] - m)
            & (self._ortho_xy_m[:, 1] < fp[3] + m)
        )
        if len(sel) < p.min_inliers:
            return fallback_pose(
                self.intrinsics, frame_idx, t, prior, self.name, ("outside the orthoimage",)
            )
        knn = self._matcher.knnMatch(kps.desc, self._ortho_desc[sel], k=2)
        q_idx, t_idx = [], []
        for pair in knn:
            if len(pair) == 2 and pair[0].distance < p.ortho_ratio * pair[1].distance:
                q_idx.append(pair[0].queryIdx)
                t_idx.append(pair[0].trainIdx)
        if len(q_idx) < p.min_inliers:
            return fallback_pose(
                self.intrinsics, frame_idx, t, prior, self.name, ("few orthoimage matches",)
            )
        src = kps.xy_px[q_idx]
        dst = self._ortho_xy_m[sel][t_idx]
        H, inl = cv2.findHomography(src, dst, cv2.RANSAC, p.ransac_thresh_m, maxIters=1000)
        n_inl = int(inl.sum()) if inl is not None else 0
        if H is None or n_inl < p.min_inliers:
            return fallback_pose(
                self.intrinsics, frame_idx, t, prior, self.name, ("few orthoimage inliers",)
            )
        H_full = H @ self._full_to_proc
        H_full = H_full / H_full[2, 2]
        pose = pose_from_homography(self.intrinsics, H_full)
        if pose is None:
            return fallback_pose(
                self.intrinsics, frame_idx, t, prior, self.name, ("degenerate homography",)
            )
        q = min(1.0, n_inl / 50.0)
        return FramePose(frame_idx, t, pose, H_full, q, REASON_OK, self.name, n_inl)

    def close(self) -> None:
        """Nothing to flush."""
