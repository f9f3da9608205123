"""Anchoring to the world: a reference orthophoto's features and a key frame's match to them.

Features (:func:`extract_features`) are SIFT keypoints of the reference, at its own
resolution, extracted once in overlapping tiles (``tile_px`` plus a margin; a keypoint is
kept by the tile whose core holds it) with the no-data area masked out, and stored with
their local positions in metres. :class:`ReferenceFeatures` keeps them behind a k-d tree
of those positions, so a key frame is matched only against the features inside the GPS
prior's window.

Matching a key frame (:meth:`ReferenceMatcher.match`), in order, each step a reason when
it fails:

1. *window*: the prior pose's ground footprint, grown by ``search_margin_m``; fewer than
   ``min_inliers`` reference features in it means the reference does not cover the frame;
2. *descriptors*: each frame keypoint's two nearest reference descriptors, Lowe's ratio
   test (``ratio``);
3. *geometry*: a RANSAC nadir-pose fit (the fast method's own 4-DOF model,
   :func:`skyquery.align.pose.fit_nadir_pose`) with ``ransac_thresh_m`` and at least
   ``min_inliers`` inliers that are also at least ``min_inlier_frac`` of the ratio-test
   matches (a wrong place gives a few chance inliers among many matches);
4. *agreement with the prior*: the fitted pose within ``max_dev_m`` (position),
   ``max_dev_deg`` (heading) and 20 % (height) of the telemetry. A reference shifted by
   20 m, or a repeated pattern matched a period away, fails here.

A match that passes all four is the frame's pose in the reference's frame; anything else
leaves the frame to the map and the GPS, with the reason. The simulator's orthoimage has
no cars; a real reference differs in season and light: the ratio test, RANSAC and the
inlier share are what keep those from giving a wrong pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from skyquery.align.keypoints import Keypoints
from skyquery.align.pose import fit_nadir_pose, ground_points
from skyquery.align.reference_io import ReferenceImage
from skyquery.arrays import FloatArray
from skyquery.errors import ParamError
from skyquery.geo.camera import Intrinsics, Pose


@dataclass(frozen=True)
class ReferenceParams:
    """How a reference is described and matched (see the module docstring).

    Parameters
    ----------
    tile_px : int
        Side of the SIFT tiles of the reference.
    features_per_tile : int
        SIFT keypoints kept per tile (OpenCV's ``nfeatures``).
    ratio : float
        Lowe's ratio test of the descriptor matches.
    ransac_thresh_m : float
        Inlier threshold of the pose fit, in ground metres.
    min_inliers : int
        Fewest inliers of an accepted match.
    min_inlier_frac : float
        Fewest inliers as a share of the ratio-test matches.
    search_margin_m : float
        Margin around the prior footprint within which reference features are candidates
        (it covers the GPS error).
    max_dev_m, max_dev_deg : float
        Largest distance (metres) and heading difference (degrees) of an accepted match
        from the telemetry pose.
    weight : int
        Weight of an anchored observation: a stable group seen in a matched key frame is
        observed under the reference pose with this many observations' weight, so that
        the frames up to the next key frame are placed from it by the image motion
        (the GPS observations in between hardly move the groups).
    votes : int
        Votes in the global groups of a stable group closed while anchored (an anchored
        pass outweighs that many GPS-placed passes of earlier flights).
    max_age_s : float
        How long (stream seconds) after the last accepted match the frames in between
        stay anchored (the measured offset of the telemetry to the reference is applied).
    smooth_s : float
        Time constant of the smoothing of that offset.
    """

    tile_px: int = 1024
    features_per_tile: int = 6000
    ratio: float = 0.8
    ransac_thresh_m: float = 0.6
    min_inliers: int = 15
    min_inlier_frac: float = 0.25
    search_margin_m: float = 15.0
    max_dev_m: float = 8.0
    max_dev_deg: float = 10.0
    weight: int = 1000
    votes: int = 20
    max_age_s: float = 10.0
    smooth_s: float = 2.0

    def __post_init__(self) -> None:
        for name in ("tile_px", "features_per_tile", "min_inliers", "weight", "votes"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParamError(f"ReferenceParams.{name} must be an integer >= 1, got {v!r}")
        if self.tile_px < 64:
            raise ParamError(f"ReferenceParams.tile_px must be >= 64, got {self.tile_px!r}")
        if self.min_inliers < 4:
            raise ParamError(f"ReferenceParams.min_inliers must be >= 4, got {self.min_inliers!r}")
        for name in ("ransac_thresh_m", "search_margin_m", "max_dev_m", "max_dev_deg"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ParamError(f"ReferenceParams.{name} must be a finite number > 0, got {v!r}")
        for name in ("max_age_s", "smooth_s"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ParamError(f"ReferenceParams.{name} must be a finite number > 0, got {v!r}")
        for name in ("ratio", "min_inlier_frac"):
            v = float(getattr(self, name))
            if not (0.0 < v <= 1.0):
                raise ParamError(f"ReferenceParams.{name} must be in (0, 1], got {v!r}")


@dataclass(frozen=True, eq=False)
class ReferenceFeatures:
    """A reference's SIFT features: local positions (N, 2) metres and descriptors (N, 128).

    ``sha256`` names the reference file they came from, ``resolution_m`` its pixel size
    and ``bounds_m`` its extent; ``extract_s`` is what extracting them cost (seconds).
    """

    xy_m: FloatArray
    desc: npt.NDArray[np.float32]
    bounds_m: tuple[float, float, float, float]
    resolution_m: float
    sha256: str
    extract_s: float = 0.0
    _tree: cKDTree = field(init=False, repr=False)

    def __post_init__(self) -> None:
        xy = np.asarray(self.xy_m, dtype=np.float64).reshape(-1, 2)
        desc = np.asarray(self.desc, dtype=np.float32).reshape(-1, 128)
        if len(xy) != len(desc):
            raise ParamError(
                f"reference features need one descriptor per position, got {len(desc)} "
                f"descriptors for {len(xy)} positions"
            )
        object.__setattr__(self, "xy_m", xy)
        object.__setattr__(self, "desc", desc)
        object.__setattr__(self, "_tree", cKDTree(xy if len(xy) else np.zeros((0, 2))))

    def __len__(self) -> int:
        return len(self.xy_m)

    def within(self, bounds_m: tuple[float, float, float, float]) -> npt.NDArray[np.int64]:
        """Indices of the features inside ``(x0, y0, x1, y1)`` (a k-d tree query)."""
        if len(self) == 0:
            return np.zeros(0, dtype=np.int64)
        x0, y0, x1, y1 = bounds_m
        c = ((x0 + x1) / 2, (y0 + y1) / 2)
        r = 0.5 * math.hypot(x1 - x0, y1 - y0)
        idx = np.asarray(self._tree.query_ball_point(c, r), dtype=np.int64)
        if len(idx) == 0:
            return idx
        xy = self.xy_m[idx]
        m = (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
        return np.sort(idx[m])


def extract_features(
    ref: ReferenceImage, params: ReferenceParams | None = None
) -> ReferenceFeatures:
    """SIFT features of a reference, tile by tile at its own resolution (see the module)."""
    import time

    p = params or ReferenceParams()
    c0 = time.perf_counter()
    sift = cv2.SIFT_create(nfeatures=p.features_per_tile)  # type: ignore[attr-defined]
    h, w = ref.gray.shape
    t, m = p.tile_px, 32
    # Keypoints at the edge of the data respond to the fill, not to the ground.
    mask_all = cv2.erode(ref.valid.astype(np.uint8) * 255, np.ones((9, 9), np.uint8))
    xy_parts: list[FloatArray] = []
    desc_parts: list[npt.NDArray[np.float32]] = []
    for r0 in range(0, h, t):
        for c0_ in range(0, w, t):
            ra, rb = max(r0 - m, 0), min(r0 + t + m, h)
            ca, cb = max(c0_ - m, 0), min(c0_ + t + m, w)
            mask = np.ascontiguousarray(mask_all[ra:rb, ca:cb])
            if not mask.any():
                continue
            kp, desc = sift.detectAndCompute(np.ascontiguousarray(ref.gray[ra:rb, ca:cb]), mask)
            if not kp or desc is None:
                continue
            uv = np.asarray(cv2.KeyPoint_convert(kp), dtype=np.float64) + 0.5  # type: ignore[attr-defined]
            uv += (ca, ra)
            core = (uv[:, 0] >= c0_) & (uv[:, 0] < c0_ + t) & (uv[:, 1] >= r0) & (uv[:, 1] < r0 + t)
            xy_parts.append(ref.px_to_local(uv[core]))
            desc_parts.append(np.asarray(desc, dtype=np.float32)[core])
    xy = np.concatenate(xy_parts) if xy_parts else np.zeros((0, 2))
    d = np.concatenate(desc_parts) if desc_parts else np.zeros((0, 128), np.float32)
    return ReferenceFeatures(
        xy, d, ref.bounds_m, ref.resolution_m, ref.sha256, time.perf_counter() - c0
    )


@dataclass(frozen=True)
class ReferenceMatch:
    """The outcome of matching one key frame to the reference.

    ``pose`` is the frame's pose in the reference's frame when the match was accepted
    (None otherwise), with its inlier count and RMS residual (metres); ``reason`` is
    ``""`` when accepted, else why not (``"reference: ..."``).
    """

    pose: Pose | None
    n_inliers: int
    rms_m: float
    reason: str

    @property
    def ok(self) -> bool:
        """Whether the match was accepted."""
        return self.pose is not None


class ReferenceMatcher:
    """Matches key frames' SIFT keypoints to a reference's features.

    Parameters
    ----------
    features : ReferenceFeatures
        The reference's features (extracted once per region, cached in the store).
    params : ReferenceParams
        Thresholds.
    """

    def __init__(self, features: ReferenceFeatures, params: ReferenceParams | None = None) -> None:
        self.features = features
        self.params = params or ReferenceParams()
        self._matcher = cv2.BFMatcher(cv2.NORM_L2)
        #: Accepted matches and attempts so far.
        self.n_matched = 0
        self.n_tried = 0

    def match(
        self, kps: Keypoints, proc: Intrinsics, prior: Pose, check: Pose | None = None
    ) -> ReferenceMatch:
        """Match a key frame (keypoints at the processing scale of ``proc``).

        ``prior`` places the search window; ``check`` (default ``prior``) is the
        telemetry pose the result must agree with.
        """
        p = self.params
        self.n_tried += 1
        check = check or prior
        corners = np.array(
            [
                [0.0, 0.0],
                [proc.width_px, 0.0],
                [proc.width_px, proc.height_px],
                [0.0, proc.height_px],
            ]
        )
        cn = proc.pixel_to_normalized(corners)
        g = ground_points(cn[:, 0], cn[:, 1], prior)
        mg = p.search_margin_m
        win = (g[:, 0].min() - mg, g[:, 1].min() - mg, g[:, 0].max() + mg, g[:, 1].max() + mg)
        cand = self.features.within(win)
        if len(cand) < p.min_inliers:
            rb = self.features.bounds_m
            inside = win[0] < rb[2] and win[2] > rb[0] and win[1] < rb[3] and win[3] > rb[1]
            what = "few reference features here" if inside else "outside the reference"
            return ReferenceMatch(None, 0, math.nan, f"reference: {what} ({len(cand)})")
        if len(kps) < p.min_inliers:
            return ReferenceMatch(None, 0, math.nan, f"reference: few frame keypoints ({len(kps)})")
        knn = self._matcher.knnMatch(kps.desc, self.features.desc[cand], k=2)
        pairs = np.array(
            [
                (m[0].queryIdx, m[0].trainIdx)
                for m in knn
                if len(m) == 2 and m[0].distance < p.ratio * m[1].distance
            ],
            dtype=np.int64,
        ).reshape(-1, 2)
        if len(pairs) < p.min_inliers:
            return ReferenceMatch(
                None, 0, math.nan, f"reference: few descriptor matches ({len(pairs)})"
            )
        xn = proc.pixel_to_normalized(kps.xy_px[pairs[:, 0]])
        world = self.features.xy_m[cand[pairs[:, 1]]]
        fit = fit_nadir_pose(xn[:, 0], xn[:, 1], world, p.ransac_thresh_m, p.min_inliers)
        if fit is None:
            return ReferenceMatch(
                None, 0, math.nan, f"reference: no consistent match ({len(pairs)} matches)"
            )
        pose, inl, rms = fit
        n_inl = int(inl.sum())
        if n_inl < p.min_inlier_frac * len(pairs):
            return ReferenceMatch(
                None,
                n_inl,
                rms,
                f"reference: {n_inl} of {len(pairs)} matches consistent "
                f"(< {p.min_inlier_frac:.0%})",
            )
        dev_m = math.hypot(pose.x_m - check.x_m, pose.y_m - check.y_m)
        dev_deg = abs(math.degrees(math.remainder(pose.yaw_rad - check.yaw_rad, 2 * math.pi)))
        if dev_m > p.max_dev_m or dev_deg > p.max_dev_deg:
            return ReferenceMatch(
                None,
                n_inl,
                rms,
                f"reference: match {dev_m:.1f} m / {dev_deg:.1f} deg from the telemetry "
                f"(limit {p.max_dev_m:g} m / {p.max_dev_deg:g} deg)",
            )
        if abs(pose.h_m - check.h_m) > max(0.2 * check.h_m, 5.0):
            return ReferenceMatch(
                None,
                n_inl,
                rms,
                f"reference: match height {pose.h_m:.1f} m against {check.h_m:.1f} m",
            )
        self.n_matched += 1
        return ReferenceMatch(pose, n_inl, rms, "")
