"""After a video flight: a key-frame bundle adjustment that ties the fast poses to the GCPs.

The fast method's poses are good relative to each other (image motion) and as good as the
GPS and compass in absolute terms (1-3 m). Ground control points fix the absolute part,
but a frame seldom shows more than one of them, and one point fixes a frame's position at
that point, not its heading or height: moving each frame onto its points
(:func:`skyquery.align.reference_gcp.gcp_pose`, the online anchor) leaves the rest of the
image as wrong as the heading is. This pass solves the whole flight at once instead:

1. :class:`KeyFrames` keeps a frame every ``key_every_s`` seconds (grayscale, at the
   processing scale) with the fast method's pose while the flight is aligned.
2. :func:`adjust_to_gcps` treats the key frames as a photo set: SIFT matches between key
   frames whose poses overlap (:func:`skyquery.align.photos.match_pairs`), chained into
   ground landmarks, and the photo path's bundle adjustment
   (:func:`skyquery.align.photo_ba.bundle_adjust`) solves every key frame's
   ``(x, y, h, yaw)`` from the landmarks' rays, the control points seen in the key frames
   (weighted by their pixel noise) and the fast poses as a weak prior
   (``prior_sigma_m``). The landmarks tie the key frames together rigidly, so a point
   seen in one key frame fixes the heading of the key frames around it too.
3. Every frame's pose moves by its key frames' correction (adjusted minus fast pose),
   interpolated in time: the image motion between key frames is kept as the fast method
   measured it.

Long flights are solved in blocks of at most ``max_keys`` key frames that overlap by
``block_overlap``, in order, so memory and time grow with the flight's length, not its
square. The key frames a block shares with the one before enter it as priors at their
adjusted poses, held to a few centimetres, so the control points' datum carries on
through blocks that show none; each key frame takes its pose from the block in which it
lies most central. A block with neither such key frames nor ``min_control`` control
observations of at least ``min_points`` points (the flight before its first points) is not
adjusted: one point fixes a position, not a heading, and a block solved on one turns about
it and ends worse than the fast poses. Its frames keep the fast poses, except within
``hold_s`` of an adjusted key frame, whose correction still holds there (the GPS error
drifts over minutes).

Examples
--------
>>> keys = KeyFrames(every_s=2 / 3, scale=0.25)
>>> # for each frame: out = aligner.push(k, t, image, fix); keys.offer(out, image)
>>> # adjusted = adjust_to_gcps(outputs, keys, camera, VideoGcps.from_gcp_list(gl), region)
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from skyquery.align.keypoints import prepare
from skyquery.align.photo_ba import ControlPoints, bundle_adjust, chain_landmarks
from skyquery.align.photo_types import PhotoAlignParams, PhotoSet
from skyquery.align.photos import match_pairs
from skyquery.align.reference_gcp import FrameGcps, VideoGcps
from skyquery.align.types import FramePose, Image, pose_homography
from skyquery.arrays import FloatArray, IndexArray
from skyquery.errors import ParamError
from skyquery.geo.camera import Intrinsics, Pose
from skyquery.geo.crs import Region, wrap_angle_rad


@dataclass(frozen=True)
class GcpAdjustParams:
    """Settings of :func:`adjust_to_gcps` (tuned on one simulated flight, see
    bench/align_anchor.py).

    Parameters
    ----------
    key_every_s : float
        Seconds between key frames (2/3: every 20th frame at 30 fps).
    overlap_frac : float
        Key frames are matched when their fast poses are closer than this share of the
        footprint's longer side.
    max_keys, block_overlap : int
        Key frames solved at once, and how many of them neighbouring blocks share.
    prior_sigma_m, height_sigma_m : float
        Standard deviations of the fast poses' position and height as priors.
    gcp_sigma_px : float
        Standard deviation of a control point's marked pixel (full-resolution pixels).
    min_control, min_points : int
        Fewest control observations, and fewest distinct points among them, in a block's
        key frames for it to be adjusted on its own (a block that shares key frames with
        an adjusted one is adjusted whatever it shows).
    hold_s : float
        How long an adjusted key frame's correction holds for frames of blocks that were
        not adjusted.
    """

    key_every_s: float = 2.0 / 3.0
    overlap_frac: float = 0.4
    max_keys: int = 150
    block_overlap: int = 20
    prior_sigma_m: float = 3.0
    height_sigma_m: float = 2.0
    gcp_sigma_px: float = 1.0
    min_control: int = 3
    min_points: int = 2
    hold_s: float = 20.0

    def __post_init__(self) -> None:
        for name in ("max_keys", "min_control", "min_points"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParamError(f"GcpAdjustParams.{name} must be an integer >= 1, got {v!r}")
        if not (0 <= self.block_overlap < self.max_keys // 2):
            raise ParamError(
                f"GcpAdjustParams.block_overlap must be in [0, max_keys / 2), got "
                f"{self.block_overlap!r} with max_keys {self.max_keys}"
            )
        for name in (
            "key_every_s",
            "overlap_frac",
            "prior_sigma_m",
            "height_sigma_m",
            "gcp_sigma_px",
        ):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ParamError(f"GcpAdjustParams.{name} must be a finite number > 0, got {v!r}")
        if not (self.hold_s >= 0):
            raise ParamError(f"GcpAdjustParams.hold_s must be >= 0, got {self.hold_s!r}")


@dataclass
class KeyFrames:
    """The key frames of a flight being aligned: grayscale at ``scale``, with their poses.

    Offer every frame with the pose the aligner gave it; one with a pose is kept when
    ``every_s`` seconds have passed since the last one kept (about 130 kB at 1080p and
    scale 0.25).
    """

    every_s: float
    scale: float
    frame_idx: list[int] = field(default_factory=list)
    t: list[float] = field(default_factory=list)
    poses: list[Pose] = field(default_factory=list)
    images: list[Image] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.frame_idx)

    def offer(self, frame: FramePose, image: Image | None) -> None:
        """Keep ``frame`` (and a small gray copy of ``image``) if it is a key frame."""
        if image is None or frame.pose is None:
            return
        # A millisecond's slack: 20 frames at 30 fps are 2/3 s to rounding.
        if self.t and frame.t - self.t[-1] < self.every_s - 1e-3:
            return
        self.frame_idx.append(frame.frame_idx)
        self.t.append(frame.t)
        self.poses.append(frame.pose)
        self.images.append(prepare(image, self.scale))


@dataclass(frozen=True)
class GcpAdjustment:
    """The adjusted frames and what the adjustment saw.

    ``n_keys`` key frames (``n_adjusted`` of them in adjusted blocks), ``n_pairs``
    matched key-frame pairs, ``n_landmarks`` chained landmarks, ``n_control`` control
    observations in the key frames, ``n_blocks`` blocks solved, ``seconds`` spent.
    """

    frames: list[FramePose]
    n_keys: int
    n_adjusted: int
    n_pairs: int
    n_landmarks: int
    n_control: int
    n_blocks: int
    seconds: float


def adjust_to_gcps(
    frames: Sequence[FramePose],
    keys: KeyFrames,
    intr: Intrinsics,
    gcps: VideoGcps,
    region: Region,
    params: GcpAdjustParams | None = None,
) -> GcpAdjustment:
    """Adjust a flight's frame poses to its ground control points (see the module docstring).

    ``frames`` are the aligner's outputs, in order; ``keys`` the key frames kept while
    they were made; ``intr`` the full-resolution camera the GCP pixels refer to.
    """
    p = params or GcpAdjustParams()
    c0 = time.perf_counter()
    n = len(keys)
    fwd = np.array([[q.x_m, q.y_m, q.h_m, q.yaw_rad] for q in keys.poses], dtype=np.float64)
    fwd = fwd.reshape(n, 4)
    solved = np.full((n, 4), np.nan)  # per key frame: the adjusted x, y, h, yaw
    centrality = np.full(n, -1.0)
    control = [_control_rows(gcps.get(i)) for i in keys.frame_idx]
    n_pairs = n_lms = n_blocks = 0
    for lo, hi in _blocks(n, p.max_keys, p.block_overlap):
        idx = np.arange(lo, hi)
        pose, n_pr, n_lm = _solve_block(keys, idx, fwd, solved, control, intr, region, p)
        if pose is None:
            continue
        n_blocks += 1
        n_pairs += n_pr
        n_lms += n_lm
        # Central keys of a block are better tied than its edges: take the most central.
        c = np.minimum(idx - lo, hi - 1 - idx).astype(np.float64)
        better = (c > centrality[idx]) & np.isfinite(pose[:, 0])
        solved[idx[better]] = pose[better]
        centrality[idx[better]] = c[better]
    corr = solved - fwd
    corr[:, 3] = wrap_angle_rad(corr[:, 3])
    adjusted = _apply(frames, keys, corr, intr, p.hold_s)
    return GcpAdjustment(
        adjusted,
        n,
        int(np.sum(np.isfinite(corr[:, 0]))),
        n_pairs,
        n_lms,
        sum(len(c[0]) for c in control),
        n_blocks,
        time.perf_counter() - c0,
    )


def _blocks(n: int, size: int, overlap: int) -> list[tuple[int, int]]:
    """``[lo, hi)`` ranges of at most ``size`` covering ``range(n)``, sharing ``overlap``."""
    if n <= size:
        return [(0, n)] if n else []
    step = size - overlap
    out = []
    lo = 0
    while lo + size < n:
        out.append((lo, lo + size))
        lo += step
    out.append((max(n - size, 0), n))
    return out


#: A key frame adjusted in the block before keeps its pose to a few centimetres: the
#: prior's standard deviations times this.
CHAINED_PRIOR_SCALE = 0.02


#: A key frame's control observations: pixels (N, 2), ground (N, 2), heights (N,), labels.
ControlRows = tuple[FloatArray, FloatArray, FloatArray, tuple[str, ...]]


def _control_rows(g: FrameGcps | None) -> ControlRows:
    """The control observations of a key frame (none without ``g``)."""
    if g is None:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), ()
    return g.uv_px, g.xyz_m[:, :2], g.xyz_m[:, 2], g.labels


def _solve_block(
    keys: KeyFrames,
    idx: IndexArray,
    fwd: FloatArray,
    solved: FloatArray,
    control: list[ControlRows],
    intr: Intrinsics,
    region: Region,
    p: GcpAdjustParams,
) -> tuple[FloatArray | None, int, int]:
    """One block's adjusted key-frame poses (NaN where untied), pairs, landmarks.

    Key frames adjusted in the block before are priors at their adjusted poses with a
    small standard deviation, so a block's datum carries into the next; a block with
    neither those nor ``min_control`` control observations of ``min_points`` points is not
    solved (None).
    """
    ki = [int(i) for i in idx]
    chained = np.isfinite(solved[idx, 0])
    n_ctl = sum(len(control[i][0]) for i in ki)
    n_pts = len({lb for i in ki for lb in control[i][3]})
    if (n_ctl < p.min_control or n_pts < p.min_points) and not chained.any():
        return None, 0, 0
    P = np.where(chained[:, None], solved[idx], fwd[idx])
    img = keys.images[ki[0]]
    photos = PhotoSet(
        Path("."),
        tuple(f"frame {keys.frame_idx[i]}" for i in ki),
        region,
        np.array([keys.t[i] for i in ki]),
        P[:, :2].copy(),
        P[:, 2].copy(),
        intr,
        [keys.images[i] for i in ki],
        np.array([img.shape[1] / intr.width_px, img.shape[0] / intr.height_px]),
    )
    pp = PhotoAlignParams(
        overlap_frac=p.overlap_frac,
        gps_sigma_m=p.prior_sigma_m,
        height_sigma_m=p.height_sigma_m,
        fit_distortion=False,
        gcp_sigma_px=p.gcp_sigma_px,
    )
    pairs = match_pairs(photos, pp)
    lms = chain_landmarks(len(ki), pairs)
    if lms.n_landmarks == 0:
        return None, len(pairs), 0
    rows = [(j, control[i]) for j, i in enumerate(ki) if len(control[i][0])]
    ctl = None
    if rows:
        ctl = ControlPoints(
            np.concatenate([np.full(len(c[0]), j, dtype=np.intp) for j, c in rows]),
            np.vstack([c[0] for _, c in rows]),
            np.vstack([c[1] for _, c in rows]),
            np.concatenate([c[2] for _, c in rows]),
            p.gcp_sigma_px,
        )
    scale = np.where(chained, CHAINED_PRIOR_SCALE, 1.0)
    pose, _, _ = bundle_adjust(photos, lms, P[:, 3].copy(), pp, ctl, scale)
    # A key frame that no landmark reaches is not tied to the others: no correction.
    tied = np.bincount(lms.photo, minlength=len(ki)) > 0
    pose[~tied] = np.nan
    return pose, len(pairs), lms.n_landmarks


def _apply(
    frames: Sequence[FramePose],
    keys: KeyFrames,
    corr: FloatArray,
    intr: Intrinsics,
    hold_s: float,
) -> list[FramePose]:
    """Move every frame by its key frames' correction, interpolated in time."""
    ok = np.isfinite(corr[:, 0])
    if not ok.any():
        return list(frames)
    tk = np.asarray(keys.t, dtype=np.float64)[ok]
    ck = corr[ok]
    # Unwrap the heading corrections so that interpolation does not cross +-pi.
    ck[:, 3] = np.unwrap(ck[:, 3])
    # All frames at once: each frame's nearest adjusted key frame and the interpolation.
    t = np.array([f.t for f in frames], dtype=np.float64)
    j = np.searchsorted(tk, t)
    near = np.minimum(
        np.abs(t - tk[np.minimum(j, len(tk) - 1)]), np.abs(t - tk[np.maximum(j - 1, 0)])
    )
    c = np.column_stack([np.interp(t, tk, ck[:, m]) for m in range(4)])
    yaw = wrap_angle_rad([f.pose.yaw_rad if f.pose is not None else 0.0 for f in frames] + c[:, 3])
    out = []
    for i, f in enumerate(frames):
        q = f.pose
        if q is None or near[i] > hold_s:
            out.append(f)
            continue
        pose = Pose(q.x_m + float(c[i, 0]), q.y_m + float(c[i, 1]), q.h_m + float(c[i, 2]),
                    float(yaw[i]))  # fmt: skip
        out.append(replace(f, pose=pose, H_img_to_world=pose_homography(intr, pose)))
    return out
