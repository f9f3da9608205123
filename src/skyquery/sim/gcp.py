"""Simulated ground control points: surveyed markers on the ground and their pixels in frames.

A surveyor lays painted markers well spread over the area a flight covers and measures
them; someone then marks each one in the images that show it. The simulator does the same
with its truth:

1. :func:`place_gcps` picks ``n`` ground points (height 0, the simulator's flat ground),
   well spread over the ground the images see well: candidates on a jittered grid over the
   flown area, kept where they are seen in at least ``min_views`` images and at least a
   quarter as many as the best-seen candidate, then farthest-point selection starting from
   the candidate farthest from their centroid (so the corners come first, then the middle).
2. :func:`observe_gcps` projects them through each true pose
   (:meth:`skyquery.geo.camera.Camera.world_to_pixel`) and adds Gaussian pixel noise of a
   stated standard deviation (per axis, full-resolution pixels) to every marked pixel; a
   point counts as seen where it lies at least ``margin_px`` inside the image.
3. :func:`write_flight_gcps` does both for a flight directory the simulator wrote (true
   poses from ``groundtruth/poses.csv``, camera and region from flight.json) and writes
   ``gcp_list.txt`` in OpenDroneMap's format (:mod:`skyquery.align.gcp_file`) in the WGS84
   UTM zone of the region's anchor, with image names ``video.mp4:FRAME``. It adds the file
   to flight.json's list of files.

The markers are not drawn into the video: a GCP's pixel is its true projection plus the
stated noise, which is what a careful marker gives, and what the accuracy is measured
against.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skyquery.align.gcp_file import CHECK_PREFIX, Gcp, utm_crs_text, write_gcp_list
from skyquery.arrays import FloatArray
from skyquery.errors import ParamError
from skyquery.flight.groundtruth import read_poses
from skyquery.flight.io import (
    FILES_KEY,
    FLIGHT_JSON,
    GROUNDTRUTH_DIR,
    VIDEO_NAMES,
    read_flight_meta,
    write_flight_json,
)
from skyquery.flight.model import Flight
from skyquery.geo.camera import Camera, Intrinsics, Pose

#: The file name OpenDroneMap (and a flight directory) uses.
GCP_LIST_TXT = "gcp_list.txt"
#: Most points a simulated survey lays.
MAX_GCPS = 100
#: A laid point is seen in at least this share of the images of the best-seen ground.
MIN_VIEW_FRAC = 0.25
#: Frames sampled to find where points are seen (a long video has tens of thousands).
_MAX_PLACE_FRAMES = 600


@dataclass(frozen=True)
class GcpSimParams:
    """How the simulated survey lays and marks its points.

    Parameters
    ----------
    n_gcps : int
        Control points to lay (1 to :data:`MAX_GCPS`).
    noise_px : float
        Standard deviation of a marked pixel, per axis, in full-resolution pixels (>= 0).
    n_checks : int
        Check points laid besides them (labels ``chk1``, ``chk2``, ...).
    seed : int
        Seeds the layout's jitter and the pixel noise.
    margin_px : float
        A point is marked in an image where it lies at least this far inside the border.
    min_views : int
        Fewest images (of those sampled) a laid point must be seen in.
    spacing_m : float
        Spacing of the candidate grid.
    frame_stride : int
        Mark the points in every ``frame_stride``-th frame of a video (1: every frame).
    """

    n_gcps: int = 5
    noise_px: float = 1.0
    n_checks: int = 0
    seed: int = 0
    margin_px: float = 20.0
    min_views: int = 2
    spacing_m: float = 2.0
    frame_stride: int = 1

    def __post_init__(self) -> None:
        if not (1 <= self.n_gcps <= MAX_GCPS):
            raise ParamError(f"expected a GCP count in [1, {MAX_GCPS}], got {self.n_gcps}")
        if not (0 <= self.n_checks <= MAX_GCPS):
            raise ParamError(
                f"expected a check point count in [0, {MAX_GCPS}], got {self.n_checks}"
            )
        if not (math.isfinite(self.noise_px) and self.noise_px >= 0):
            raise ParamError(f"expected a GCP pixel noise >= 0 px, got {self.noise_px!r}")
        for name in ("margin_px", "spacing_m"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ParamError(f"GcpSimParams.{name} must be a finite number > 0, got {v!r}")
        for name in ("min_views", "frame_stride"):
            if int(getattr(self, name)) < 1:
                raise ParamError(f"GcpSimParams.{name} must be >= 1, got {getattr(self, name)}")


def place_gcps(
    poses: Sequence[Pose],
    intr: Intrinsics,
    n: int,
    seed: int = 0,
    margin_px: float = 20.0,
    min_views: int = 2,
    spacing_m: float = 2.0,
) -> FloatArray:
    """``n`` well-spread ground points (n, 2) that ``poses`` see well (module docstring).

    Raises
    ------
    ParamError
        Fewer than ``n`` candidate points are seen that often.
    """
    rng = np.random.default_rng(seed)
    foot = np.array([Camera(intr, p).footprint(samples_per_side=2).bounds for p in poses])
    x0, y0 = foot[:, 0].min(), foot[:, 1].min()
    x1, y1 = foot[:, 2].max(), foot[:, 3].max()
    gx, gy = np.meshgrid(np.arange(x0, x1, spacing_m), np.arange(y0, y1, spacing_m))
    cand = np.column_stack([gx.ravel(), gy.ravel()])
    cand = cand + rng.uniform(-0.5, 0.5, cand.shape) * spacing_m
    views = np.zeros(len(cand), dtype=np.int64)
    for p in poses:
        views += _inside(Camera(intr, p), cand, margin_px)
    cand = cand[views >= max(min_views, MIN_VIEW_FRAC * views.max())]
    if len(cand) < n:
        raise ParamError(
            f"expected room for {n} ground control points seen in >= {min_views} images, "
            f"got {len(cand)} candidate points"
        )
    # Farthest-point selection: each new point is the candidate farthest from those chosen.
    first = int(np.argmax(np.hypot(*(cand - cand.mean(axis=0)).T)))
    chosen = [first]
    d = np.hypot(*(cand - cand[first]).T)
    for _ in range(n - 1):
        k = int(np.argmax(d))
        chosen.append(k)
        d = np.minimum(d, np.hypot(*(cand - cand[k]).T))
    return np.asarray(cand[chosen], dtype=np.float64)


def observe_gcps(
    points_xy_m: FloatArray,
    labels: Sequence[str],
    poses: Sequence[Pose],
    image_names: Sequence[tuple[str, int | None]],
    intr: Intrinsics,
    noise_px: float,
    seed: int = 0,
    margin_px: float = 20.0,
    z_m: float = 0.0,
) -> list[Gcp]:
    """Every (point, image) where a ground point is seen: its true pixel plus noise.

    ``image_names[k]`` is the ``(image, frame)`` of ``poses[k]``; ``z_m`` the height the
    points are written with. Rows come image by image, points in label order.

    Examples
    --------
    >>> from skyquery.sim.render import paper_camera
    >>> (g,) = observe_gcps(np.array([[10.0, 20.0]]), ["gcp1"],
    ...                     [Pose(0.0, 0.0, 100.0, math.pi / 2)], [("a.jpg", None)],
    ...                     paper_camera(), noise_px=0.0)
    >>> round(g.u_px - 960, 2), round(540 - g.v_px, 2)  # fx * 10 / 100, fx * 20 / 100
    (156.66, 313.32)
    """
    if len(labels) != len(points_xy_m):
        raise ParamError(f"expected one label per point, got {len(labels)} for {len(points_xy_m)}")
    if len(image_names) != len(poses):
        raise ParamError(f"expected one image name per pose, got {len(image_names)}")
    rng = np.random.default_rng(seed)
    pts = np.asarray(points_xy_m, dtype=np.float64).reshape(-1, 2)
    out: list[Gcp] = []
    for pose, (image, frame) in zip(poses, image_names, strict=True):
        cam = Camera(intr, pose)
        seen = _inside(cam, pts, margin_px)
        if not seen.any():
            continue
        uv = cam.ground_to_pixel(pts[seen])
        uv = uv + rng.normal(0.0, 1.0, uv.shape) * noise_px
        for (x, y), (u, v), label in zip(
            pts[seen], uv, np.asarray(labels, dtype=object)[seen], strict=True
        ):
            out.append(Gcp(str(label), float(x), float(y), z_m, float(u), float(v), image, frame))
    return out


def write_flight_gcps(flight_dir: str | Path, params: GcpSimParams | None = None) -> Path:
    """Lay and mark points for a simulated flight and write its ``gcp_list.txt``.

    The true poses are the flight's ``groundtruth/poses.csv``; the points are marked in
    every ``frame_stride``-th frame of ``video.mp4`` that sees them. flight.json's list of
    files gains ``gcp_list.txt``. Both files are replaced atomically.

    Raises
    ------
    ParamError
        ``flight_dir`` is not a simulated flight (no ground truth), or too little ground
        is seen for the points.
    """
    p = params or GcpSimParams()
    root = Path(flight_dir)
    gt = root / GROUNDTRUTH_DIR
    if not gt.is_dir():
        raise ParamError(
            f"expected a simulated flight directory with {GROUNDTRUTH_DIR}/ at {root}, found none"
        )
    meta = read_flight_meta(root)
    flight = Flight.from_dict(meta, source=str(root / FLIGHT_JSON))
    tp = read_poses(gt)
    poses = [
        Pose(float(x), float(y), float(h), float(a))
        for x, y, h, a in zip(tp.x_m, tp.y_m, tp.h_m, tp.yaw_rad, strict=True)
    ]
    frames = np.asarray(tp.frame_idx, dtype=np.int64)
    intr = flight.camera
    step = max(1, math.ceil(len(poses) / _MAX_PLACE_FRAMES))
    n_all = p.n_gcps + p.n_checks
    try:
        pts = place_gcps(poses[::step], intr, n_all, p.seed, p.margin_px, p.min_views, p.spacing_m)
    except ParamError as e:
        raise ParamError(f"{root}: {e}; the flight is written, without {GCP_LIST_TXT}") from e
    labels = [f"gcp{k + 1}" for k in range(p.n_gcps)] + [
        f"{CHECK_PREFIX}{k + 1}" for k in range(p.n_checks)
    ]
    keep = slice(None, None, p.frame_stride)
    gcps = observe_gcps(
        pts,
        labels,
        poses[keep],
        [(VIDEO_NAMES[0], int(f)) for f in frames[keep]],
        intr,
        p.noise_px,
        p.seed + 1,
        p.margin_px,
    )
    region = flight.region
    dest = root / GCP_LIST_TXT
    tmp = root / f".{GCP_LIST_TXT}.tmp"
    write_gcp_list(tmp, gcps, region, utm_crs_text(region.anchor_lon, region.anchor_lat))
    os.replace(tmp, dest)
    files = flight.extra.get(FILES_KEY)
    if isinstance(files, list) and GCP_LIST_TXT not in files:
        flight = dataclasses.replace(
            flight, extra={**flight.extra, FILES_KEY: sorted([*files, GCP_LIST_TXT])}
        )
        tmp_json = root / f".{FLIGHT_JSON}.tmp"
        write_flight_json(flight, tmp_json)
        os.replace(tmp_json, root / FLIGHT_JSON)
    return dest


def _inside(cam: Camera, xy_m: FloatArray, margin_px: float) -> np.ndarray:
    """Which ground points project at least ``margin_px`` inside the image."""
    uv = cam.ground_to_pixel(xy_m)
    w, h = cam.intrinsics.width_px, cam.intrinsics.height_px
    with np.errstate(invalid="ignore"):
        return np.asarray(
            (uv[:, 0] >= margin_px)
            & (uv[:, 0] <= w - margin_px)
            & (uv[:, 1] >= margin_px)
            & (uv[:, 1] <= h - margin_px)
        )
