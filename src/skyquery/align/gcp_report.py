"""The ground control point report of a photo alignment, as OpenDroneMap's report gives it.

For every point of the alignment's gcp list (:attr:`PhotoAlignment.gcp`), control and
check points alike, :func:`gcp_report` measures, at the solved poses and lens:

- **the horizontal error** ``dx_m, dy_m``: where the marked pixels' rays reach the point's
  surveyed height (the mean over its images) minus the surveyed point. That is where the
  aligned photos (and their mosaic) put the point.
- **the height error** ``dz_m``: the point triangulated from its rays (least squares over
  two or more images) minus its surveyed height; NaN for a point marked in one image.
- **the reprojection residual** ``rms_px``: the surveyed point projected into each of its
  images minus the marked pixel, RMS over the images, in full-resolution pixels of the
  undistorted image.

Control points are in the solve, so their errors are residuals; check points (label
``chk...``, or held out by :func:`hold_out_checkpoints`) are not, so their errors measure
the alignment. The summary gives, per group, the mean, standard deviation and RMSE of each
axis and the horizontal RMSE, in metres.

**Flagged points:** a point whose ``rms_px`` exceeds ``flag_k`` (3) times the median
``rms_px`` of the control points, and ``flag_k`` times the stated pixel noise
(``gcp_sigma_px``), is flagged: most likely it was marked at the wrong pixel, typed with
wrong coordinates, or moved. The robust (Huber) solve has already down-weighted it.

:func:`write_gcp_report` writes ``gcp_report.json`` (:meth:`GcpReport.to_dict`) beside the
photo outputs; :meth:`GcpReport.table_lines` is the table the CLI prints. The format and the
accuracy measured on simulated photos are in docs/align_gcp.md.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from skyquery.align.gcp_file import GcpList, read_gcp_list
from skyquery.align.photo_ba import ray_ground_xy
from skyquery.align.photo_types import PhotoSet
from skyquery.align.photos import PhotoAlignment
from skyquery.arrays import FloatArray
from skyquery.errors import ParamError

#: The file written beside the photo outputs.
GCP_REPORT_JSON = "gcp_report.json"
#: A point is flagged beyond this many times the median residual (and the stated noise).
FLAG_K = 3.0


@dataclass(frozen=True)
class PointReport:
    """One point's errors at the solution (see the module docstring).

    ``role`` is ``"control"`` or ``"check"``; ``x_m, y_m, z_m`` the surveyed point (region
    frame, the list's vertical datum); ``images`` the photos it is marked in.
    """

    label: str
    role: str
    images: tuple[str, ...]
    x_m: float
    y_m: float
    z_m: float
    dx_m: float
    dy_m: float
    dz_m: float
    rms_px: float
    flagged: bool

    @property
    def horizontal_m(self) -> float:
        """The horizontal error, ``hypot(dx_m, dy_m)``."""
        return math.hypot(self.dx_m, self.dy_m)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (NaN as null)."""
        return {
            "label": self.label,
            "role": self.role,
            "images": list(self.images),
            "surveyed_m": [self.x_m, self.y_m, self.z_m],
            "error_m": {
                "x": _num(self.dx_m),
                "y": _num(self.dy_m),
                "z": _num(self.dz_m),
                "horizontal": _num(self.horizontal_m),
            },
            "rms_px": _num(self.rms_px),
            "flagged": self.flagged,
        }


@dataclass(frozen=True)
class GcpReport:
    """The report: every point, the summary per role, the rows that were not used."""

    crs_text: str
    source: str
    sigma_px: float
    ground_z_m: float
    points: tuple[PointReport, ...]
    skipped: tuple[str, ...]
    flag_k: float = FLAG_K

    def role(self, role: str) -> tuple[PointReport, ...]:
        """The points of one role (``"control"`` or ``"check"``)."""
        return tuple(p for p in self.points if p.role == role)

    @property
    def flagged(self) -> tuple[str, ...]:
        """Labels of the flagged points."""
        return tuple(p.label for p in self.points if p.flagged)

    def summary(self, role: str) -> dict[str, Any]:
        """Mean, standard deviation and RMSE per axis, horizontal RMSE (m), RMS px."""
        pts = self.role(role)
        out: dict[str, Any] = {"n_points": len(pts)}
        for axis in ("x", "y", "z"):
            e = np.array([getattr(p, f"d{axis}_m") for p in pts], dtype=np.float64)
            e = e[np.isfinite(e)]
            out[axis] = {
                "mean_m": _num(float(e.mean())) if len(e) else None,
                "std_m": _num(float(e.std())) if len(e) else None,
                "rmse_m": _num(float(np.sqrt(np.mean(e**2)))) if len(e) else None,
                "n": len(e),
            }
        h = np.array([p.horizontal_m for p in pts], dtype=np.float64)
        px = np.array([p.rms_px for p in pts], dtype=np.float64)
        out["horizontal_rmse_m"] = _num(float(np.sqrt(np.mean(h**2)))) if len(h) else None
        out["rms_px"] = _num(float(np.sqrt(np.mean(px**2)))) if len(px) else None
        return out

    def to_dict(self) -> dict[str, Any]:
        """The content of ``gcp_report.json``."""
        return {
            "gcp_file": self.source,
            "crs": self.crs_text,
            "sigma_px": self.sigma_px,
            "ground_z_m": self.ground_z_m,
            "flag_rule": (
                f"rms_px > {self.flag_k:g} x the control points' median rms_px and > "
                f"{self.flag_k:g} x sigma_px"
            ),
            "flagged": list(self.flagged),
            "control": self.summary("control"),
            "check": self.summary("check"),
            "points": [p.to_dict() for p in self.points],
            "skipped": list(self.skipped),
        }

    def table_lines(self) -> list[str]:
        """The printed table: one line per point, then the summary of each role."""
        lines = [
            f"  {'label':<12} {'role':<7} {'images':>6} {'dx_m':>7} {'dy_m':>7} {'dz_m':>7} "
            f"{'horiz_m':>8} {'rms_px':>7}"
        ]
        for p in self.points:
            flag = "  FLAGGED" if p.flagged else ""
            lines.append(
                f"  {p.label:<12} {p.role:<7} {len(p.images):6d} {p.dx_m:7.3f} {p.dy_m:7.3f} "
                f"{p.dz_m:7.3f} {p.horizontal_m:8.3f} {p.rms_px:7.2f}{flag}"
            )
        for role in ("control", "check"):
            s = self.summary(role)
            if not s["n_points"]:
                continue
            rm = [s[a]["rmse_m"] for a in ("x", "y", "z")]
            txt = " ".join("   n/a" if v is None else f"{v:6.3f}" for v in rm)
            lines.append(
                f"  {role} points: {s['n_points']}, RMSE x y z (m): {txt}, horizontal "
                f"{s['horizontal_rmse_m']:.3f} m, {s['rms_px']:.2f} px"
            )
        if self.skipped:
            lines.append(f"  {len(self.skipped)} rows not used (see {GCP_REPORT_JSON})")
        return lines


def read_photo_gcps(path: str | Path, photos: PhotoSet, checkpoints: int = 0) -> GcpList:
    """A gcp_list.txt in ``photos``' region, with ``checkpoints`` points held out.

    Raises
    ------
    GcpFileError
        The file does not read (see :func:`skyquery.align.gcp_file.read_gcp_list`).
    ParamError
        ``checkpoints`` would leave no control point.
    """
    gcp = read_gcp_list(path, photos.region)
    return hold_out_checkpoints(gcp, checkpoints) if checkpoints else gcp


def hold_out_checkpoints(gcp: GcpList, k: int) -> GcpList:
    """Turn the ``k`` control points nearest the points' centroid into check points.

    The outer points stay in the solve (they fix the scale and rotation best) and the
    check points fall inside the area, where the alignment is interpolated, as a survey
    lays them.
    """
    ctl = [lb for lb in gcp.labels if not _is_check(gcp, lb)]
    if not (isinstance(k, int) and 0 <= k < len(ctl)):
        raise ParamError(
            f"expected --checkpoints in [0, {len(ctl) - 1}] (at least one control point "
            f"must stay), got {k} for {len(ctl)} control points"
        )
    pts = gcp.points_m()
    xy = np.array([pts[lb][:2] for lb in ctl])
    d = np.hypot(*(xy - np.array([p[:2] for p in pts.values()]).mean(axis=0)).T)
    return gcp.with_checks([ctl[i] for i in np.argsort(d, kind="stable")[:k]])


def gcp_report(al: PhotoAlignment, flag_k: float = FLAG_K) -> GcpReport:
    """The report of an alignment made with ground control points (module docstring).

    Raises
    ------
    ParamError
        The alignment was made without ground control points.
    """
    gcp = al.gcp
    if gcp is None:
        raise ParamError("expected an alignment made with ground control points, got none")
    intr = al.photos.intrinsics
    pose = np.array([[p.x_m, p.y_m, p.h_m, p.yaw_rad] for p in al.poses], dtype=np.float64)
    k = al.undistort_k
    obs = [(g, int(i)) for g, i in zip(gcp.gcps, al.gcp_photo, strict=True) if i >= 0]
    skipped = [str(s) for s in gcp.skipped] + [
        f"line {g.line}: {g.image_name} is not a photo of the set"
        for g, i in zip(gcp.gcps, al.gcp_photo, strict=True)
        if i < 0
    ]
    rows: list[dict[str, Any]] = []
    for label in gcp.labels:
        mine = [(g, i) for g, i in obs if g.label == label]
        if not mine:
            continue
        g0 = mine[0][0]
        ph = np.array([i for _, i in mine], dtype=np.intp)
        uv = np.array([[g.u_px, g.v_px] for g, _ in mine], dtype=np.float64)
        xy_n = intr.pixel_to_normalized(uv)
        dz_rel = g0.z_m - al.ground_z_m
        hit = ray_ground_xy(xy_n, pose[ph], k, np.full(len(ph), dz_rel))
        est = hit.mean(axis=0)
        rows.append(
            {
                "label": label,
                "role": "check" if g0.is_check else "control",
                "images": tuple(al.photos.files[i] for i in ph),
                "x_m": g0.x_m,
                "y_m": g0.y_m,
                "z_m": g0.z_m,
                "dx_m": float(est[0] - g0.x_m),
                "dy_m": float(est[1] - g0.y_m),
                "dz_m": _triangulated_dz(xy_n, pose[ph], k, dz_rel),
                "rms_px": _rms_reprojection_px(xy_n, pose[ph], k, g0.x_m, g0.y_m, dz_rel) * intr.fx,
            }
        )
    ctl_px = [r["rms_px"] for r in rows if r["role"] == "control"] or [r["rms_px"] for r in rows]
    limit = max(flag_k * float(np.median(ctl_px)), flag_k * _sigma(al)) if ctl_px else math.inf
    points = tuple(PointReport(**r, flagged=bool(r["rms_px"] > limit)) for r in rows)
    return GcpReport(
        gcp.crs_text, gcp.source, _sigma(al), al.ground_z_m, points, tuple(skipped), flag_k
    )


def write_gcp_report(al: PhotoAlignment, out_dir: str | Path) -> GcpReport:
    """Build the report of ``al`` and write it to ``out_dir/gcp_report.json``."""
    rep = gcp_report(al)
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    (d / GCP_REPORT_JSON).write_text(json.dumps(rep.to_dict(), indent=2), encoding="utf-8")
    return rep


# ----- geometry -----------------------------------------------------------------------------


def _undistorted(xy_n: FloatArray, k: FloatArray) -> FloatArray:
    r2 = np.sum(xy_n * xy_n, axis=1)
    return np.asarray(xy_n * (1.0 + k[0] * r2 + k[1] * r2 * r2)[:, None], dtype=np.float64)


def _ray_dirs(xy_n: FloatArray, pose: FloatArray, k: FloatArray) -> FloatArray:
    """World directions (N, 3) of the rays, per metre of depth below the camera."""
    xu = _undistorted(xy_n, k)
    s, c = np.sin(pose[:, 3]), np.cos(pose[:, 3])
    return np.column_stack(
        [s * xu[:, 0] - c * xu[:, 1], -c * xu[:, 0] - s * xu[:, 1], -np.ones(len(xu))]
    )


def _triangulated_dz(xy_n: FloatArray, pose: FloatArray, k: FloatArray, dz_rel: float) -> float:
    """Height of the rays' least-squares intersection minus the surveyed height (m)."""
    if len(pose) < 2:
        return math.nan
    d = _ray_dirs(xy_n, pose, k)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    C = pose[:, :3]
    A = np.zeros((3, 3))
    b = np.zeros(3)
    for di, ci in zip(d, C, strict=True):
        P = np.eye(3) - np.outer(di, di)
        A += P
        b += P @ ci
    if np.linalg.cond(A) > 1e12:  # parallel rays: no height
        return math.nan
    return float(np.linalg.solve(A, b)[2] - dz_rel)


def _rms_reprojection_px(
    xy_n: FloatArray, pose: FloatArray, k: FloatArray, x_m: float, y_m: float, dz_rel: float
) -> float:
    """RMS of (predicted - observed) undistorted normalised coordinates (multiply by fx)."""
    depth = pose[:, 2] - dz_rel
    ox, oy = (x_m - pose[:, 0]) / depth, (y_m - pose[:, 1]) / depth
    s, c = np.sin(pose[:, 3]), np.cos(pose[:, 3])
    pred = np.column_stack([s * ox - c * oy, -c * ox - s * oy])  # ground_xy's inverse
    e = pred - _undistorted(xy_n, k)
    return float(np.sqrt(np.mean(np.sum(e * e, axis=1))))


def _sigma(al: PhotoAlignment) -> float:
    return float(al.gcp_sigma_px)


def _is_check(gcp: GcpList, label: str) -> bool:
    return any(g.is_check for g in gcp.gcps if g.label == label)


def _num(v: float) -> float | None:
    return None if not math.isfinite(v) else round(float(v), 6)
