"""Ground control points on video: per-frame anchors of the fast method, and their residuals.

A video flight's ``gcp_list.txt`` (:mod:`skyquery.align.gcp_file`) has rows whose image
is a frame of the flight (``video.mp4:FRAME`` or ``frames/000123.jpg``). :class:`VideoGcps`
holds the control points (check points are left out of the solve) by frame.

In a frame that shows control points, :func:`gcp_pose` moves the frame's aligned pose so
that the points' pixels land on their surveyed positions: one point gives the shift, two
or more a rigid fit (shift and heading; the height stays the image's). Points whose
offset disagrees with the others by more than ``max_spread_m``, or a correction larger
than ``max_dev_m`` (a mislabelled point, a wrong frame number), are not used. The fast
aligner then treats the corrected pose as it treats a reference match: its stable groups
are observed under it with the anchor weight, and the telemetry's offset to it anchors
the frames after it (:mod:`skyquery.align.fast`).

:func:`gcp_residuals` measures every observation, control and check, against the final
poses, as OpenDroneMap's report does: per point the mean and largest ground distance
between its surveyed position and where the frame's pose puts its pixel. A point whose
residual is far off the others' (more than ``flag_factor`` times their median and more
than ``flag_min_m``) is flagged.

Heights: the aligner's ground is the plane at 0 (heights above take-off); GCP heights are
used relative to their median (a flat-ground aligner reads them relative to each other).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from skyquery.align.gcp_file import Gcp, GcpList
from skyquery.align.pose import ground_points
from skyquery.align.types import FramePose
from skyquery.arrays import FloatArray
from skyquery.errors import ParamError
from skyquery.geo.camera import Intrinsics, Pose


@dataclass(frozen=True)
class FrameGcps:
    """The control points of one frame: full-resolution pixels (N, 2), ground (N, 3)."""

    uv_px: FloatArray
    xyz_m: FloatArray
    labels: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class VideoGcps:
    """Control points of a video flight by frame index (see the module docstring)."""

    by_frame: dict[int, FrameGcps]
    n_points: int

    def __len__(self) -> int:
        return len(self.by_frame)

    def get(self, frame_idx: int) -> FrameGcps | None:
        """The control points seen in a frame, or None."""
        return self.by_frame.get(frame_idx)

    @classmethod
    def from_gcp_list(cls, gcps: GcpList) -> VideoGcps:
        """The control points of ``gcps`` whose image is a video frame or a frame file.

        Raises :class:`~skyquery.errors.ParamError` when none is (a photo set's list).
        """
        rows = [g for g in gcps.control if g.frame is not None]
        if not rows:
            raise ParamError(
                f"expected control points on video frames (image video.mp4:FRAME or "
                f"frames/NNNNNN.jpg) in {gcps.source or 'the GCP list'}, got none of "
                f"{len(gcps.gcps)} rows"
            )
        z0 = float(np.median([g.z_m for g in rows]))
        frames: dict[int, list[Gcp]] = {}
        for g in rows:
            frames.setdefault(int(g.frame or 0), []).append(g)
        out = {
            k: FrameGcps(
                np.array([[g.u_px, g.v_px] for g in gs], dtype=np.float64),
                np.array([[g.x_m, g.y_m, g.z_m - z0] for g in gs], dtype=np.float64),
                tuple(g.label for g in gs),
            )
            for k, gs in frames.items()
        }
        return cls(out, len({g.label for g in rows}))


@dataclass(frozen=True)
class GcpFix:
    """A frame's pose corrected by its control points, how many were used, and why not."""

    pose: Pose | None
    n_used: int
    reason: str


def gcp_pose(
    pose: Pose,
    intr: Intrinsics,
    g: FrameGcps,
    max_spread_m: float = 1.5,
    max_dev_m: float = 8.0,
) -> GcpFix:
    """The pose that puts the frame's control points on their surveyed positions."""
    xn = intr.pixel_to_normalized(g.uv_px)
    pred = ground_points(xn[:, 0], xn[:, 1], pose, g.xyz_m[:, 2])
    d = g.xyz_m[:, :2] - pred
    med = np.median(d, axis=0)
    keep = np.hypot(*(d - med).T) <= max_spread_m if len(d) >= 3 else np.ones(len(d), bool)
    if len(d) == 2 and math.hypot(*(d[0] - d[1])) > max_spread_m:
        return GcpFix(
            None, 0, f"GCPs {', '.join(g.labels)} disagree by more than {max_spread_m:g} m"
        )
    if not keep.any():
        return GcpFix(None, 0, "GCPs disagree with each other")
    p, q = pred[keep], g.xyz_m[keep, :2]
    theta = 0.0
    if len(p) >= 2:
        pc, qc = p - p.mean(axis=0), q - q.mean(axis=0)
        theta = math.atan2(
            float(np.sum(pc[:, 0] * qc[:, 1] - pc[:, 1] * qc[:, 0])),
            float(np.sum(pc[:, 0] * qc[:, 0] + pc[:, 1] * qc[:, 1])),
        )
        # Points close together fix the heading poorly: keep it when it is small.
        if abs(theta) > math.radians(5.0):
            theta = 0.0
    c, s = math.cos(theta), math.sin(theta)
    pm, qm = p.mean(axis=0), q.mean(axis=0)
    cx, cy = pose.x_m - pm[0], pose.y_m - pm[1]
    new_xy = (qm[0] + c * cx - s * cy, qm[1] + s * cx + c * cy)
    shift = math.hypot(new_xy[0] - pose.x_m, new_xy[1] - pose.y_m)
    if shift > max_dev_m:
        return GcpFix(None, 0, f"GCP correction of {shift:.1f} m (limit {max_dev_m:g} m)")
    fixed = Pose(new_xy[0], new_xy[1], pose.h_m, pose.yaw_rad + theta)
    return GcpFix(fixed, int(keep.sum()), "")


@dataclass(frozen=True)
class GcpResidual:
    """One point's residuals over the frames that show it (metres on the ground)."""

    label: str
    is_check: bool
    n_obs: int
    mean_m: float
    max_m: float
    flagged: bool


def gcp_residuals(
    frames: Sequence[FramePose],
    intr: Intrinsics,
    gcps: GcpList,
    flag_factor: float = 3.0,
    flag_min_m: float = 1.0,
) -> list[GcpResidual]:
    """Residual of every point (control and check) under the final frame poses."""
    poses: dict[int, Pose] = {f.frame_idx: f.pose for f in frames if f.pose is not None}
    rows = [g for g in gcps.gcps if g.frame is not None and g.frame in poses]
    if not rows:
        return []
    z0 = float(np.median([g.z_m for g in rows]))
    res: dict[str, list[float]] = {}
    check: dict[str, bool] = {}
    for g in rows:
        pose = poses[int(g.frame or 0)]
        check[g.label] = g.is_check
        xn = intr.pixel_to_normalized(np.array([[g.u_px, g.v_px]]))
        gp = ground_points(xn[:, 0], xn[:, 1], pose, g.z_m - z0)[0]
        res.setdefault(g.label, []).append(float(math.hypot(gp[0] - g.x_m, gp[1] - g.y_m)))
    means = {k: float(np.mean(v)) for k, v in res.items()}
    med = float(np.median(list(means.values())))
    return [
        GcpResidual(
            k,
            check[k],
            len(v),
            means[k],
            float(np.max(v)),
            means[k] > max(flag_factor * med, flag_min_m),
        )
        for k, v in res.items()
    ]


class GcpOffset:
    """The telemetry's offset to the control points, from the GCP observations so far.

    Each observation compares a point's surveyed position ``q`` with where the telemetry
    pose (GPS and the raw compass) puts its pixel, ``p``: ``q - p = e + delta * J (p - c)``
    with ``c`` the camera's ground position, ``J`` a quarter turn, ``e`` the GPS error
    and ``delta`` the compass error. The compass error is nearly constant over a flight,
    the GPS error only over seconds. So observations are cut into blocks of ``block_s``;
    within a block ``e`` is taken as constant and removed by centring, and what is left,
    ``d_c = delta * (J (p - c))_c``, is summed over every block of the flight into one
    estimate of ``delta`` (a point moving across the image fixes it; a prior of
    ``yaw_sigma_rad`` holds it near 0 until then). ``e`` is then the mean over the last
    ``window_s`` of ``q - p - delta J (p - c)``. :attr:`yaw_sd_rad` says how well the
    compass error is known (an offset measured with a wrong heading is wrong by the
    heading error times the point's distance from the camera). Observations more than
    ``max_spread_m`` from the window's median are not used (a mislabelled point or a
    wrong frame), nor is an offset larger than ``max_offset_m`` (more than GPS is ever
    off).

    Examples
    --------
    >>> from skyquery.sim.render import paper_camera
    >>> from skyquery.geo.camera import Camera
    >>> intr = paper_camera(0.25)
    >>> truth, told = Pose(0.0, 0.0, 60.0, 0.0), Pose(1.0, -0.5, 60.0, 0.0)
    >>> q = np.array([[10.0, 5.0, 0.0]])
    >>> g = FrameGcps(Camera(intr, truth).ground_to_pixel(q[:, :2]), q, ("a",))
    >>> est = GcpOffset().add(0.0, told, intr, g)
    >>> [round(v, 3) for v in est]
    [-1.0, 0.5, 0.0]
    """

    def __init__(
        self,
        window_s: float = 3.0,
        block_s: float = 3.0,
        yaw_sigma_rad: float = math.radians(3.0),
        noise_m: float = 0.3,
        max_spread_m: float = 3.0,
        max_offset_m: float = 8.0,
    ) -> None:
        self.window_s = float(window_s)
        self.block_s = float(block_s)
        self.max_spread_m = float(max_spread_m)
        self.max_offset_m = float(max_offset_m)
        self._noise_m = float(noise_m)
        self._yaw_w = (noise_m / yaw_sigma_rad) ** 2
        #: Standard deviation of the compass-error estimate (radians) after the last add.
        self.yaw_sd_rad = float(yaw_sigma_rad)
        self._rows: list[tuple[float, FloatArray, FloatArray]] = []  # t, d (N, 2), J(p - c)
        self._block: list[tuple[FloatArray, FloatArray]] = []
        self._block_t0: float | None = None
        self._sjj = 0.0  # sums over closed blocks: sum |J l_c|^2 and sum J l_c . d_c
        self._sjd = 0.0

    @staticmethod
    def _centred_sums(block: list[tuple[FloatArray, FloatArray]]) -> tuple[float, float]:
        if not block:
            return 0.0, 0.0
        d = np.vstack([b[0] for b in block])
        jl = np.vstack([b[1] for b in block])
        dc, jc = d - d.mean(axis=0), jl - jl.mean(axis=0)
        return float(np.sum(jc * jc)), float(np.sum(jc * dc))

    def add(
        self, t: float, prior: Pose, intr: Intrinsics, g: FrameGcps
    ) -> tuple[float, float, float] | None:
        """Add a frame's observations; the offset ``(dx_m, dy_m, dyaw_rad)`` or None."""
        xn = intr.pixel_to_normalized(g.uv_px)
        p = ground_points(xn[:, 0], xn[:, 1], prior, g.xyz_m[:, 2])
        lever = p - (prior.x_m, prior.y_m)
        d = g.xyz_m[:, :2] - p
        jl = np.column_stack([-lever[:, 1], lever[:, 0]])
        self._rows.append((t, d, jl))
        self._rows = [r for r in self._rows if t - r[0] <= self.window_s]
        dw = np.vstack([r[1] for r in self._rows])
        jw = np.vstack([r[2] for r in self._rows])
        med = np.median(dw, axis=0)
        keep = np.hypot(*(dw - med).T) <= self.max_spread_m
        if not keep.any():
            return None
        ok = np.hypot(*(d - med).T) <= self.max_spread_m
        if self._block_t0 is None or t - self._block_t0 > self.block_s:
            sjj, sjd = self._centred_sums(self._block)
            self._sjj += sjj
            self._sjd += sjd
            self._block, self._block_t0 = [], t
        if ok.any():
            self._block.append((d[ok], jl[ok]))
        sjj, sjd = self._centred_sums(self._block)
        info = self._sjj + sjj + self._yaw_w
        delta = (self._sjd + sjd) / info
        self.yaw_sd_rad = self._noise_m / math.sqrt(info)
        e = np.mean(dw[keep] - delta * jw[keep], axis=0)
        if math.hypot(e[0], e[1]) > self.max_offset_m:
            return None
        return float(e[0]), float(e[1]), float(delta)
