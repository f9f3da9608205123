"""Mosaics of aligned nadir photos on the ground plane, and the ``align --photos`` outputs.

:func:`render_mosaic` warps every photo into one north-up raster of the region frame: each
raster cell's ground point goes through the photo's nadir pose into the photo (with its
lens distortion) and is sampled there. Where photos overlap, the cell takes the photo in
which it lies furthest from the image border, so each photo shows its central part and
the seams between photos are sharp: a misaligned pair shows as a break in roads, kerbs
and parking lines along the seam.

:func:`annotate_mosaic` draws a title, a scale bar and a north arrow over a mosaic's
corners; the raster keeps its size and ground geometry (``bounds_m`` still holds).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from skyquery.align.frames_table import FramesTable
from skyquery.align.photos import PhotoAlignment, consistency_m
from skyquery.arrays import FloatArray, Image
from skyquery.errors import ParamError
from skyquery.geo.camera import Camera, Intrinsics, Pose


def render_mosaic(
    images: Sequence[Image],
    intrinsics: Intrinsics,
    poses: Sequence[Pose],
    gsd_m: float = 0.2,
    bounds_m: tuple[float, float, float, float] | None = None,
) -> tuple[Image, tuple[float, float, float, float]]:
    """Warp photos into one ground raster (north up, ``gsd_m`` metres per pixel).

    Parameters
    ----------
    images : sequence of (h, w, 3) uint8
        The photos, all at one size (any processing scale of ``intrinsics``).
    intrinsics : Intrinsics
        The full-resolution camera (with its distortion).
    poses : sequence of Pose
        One nadir pose per photo.
    gsd_m : float
        Raster cell size.
    bounds_m : (xmin, ymin, xmax, ymax), optional
        The raster's extent; default: the union of the footprints.

    Returns
    -------
    (image, bounds_m)
        The BGR mosaic (black where no photo covers) and its extent.
    """
    if not (math.isfinite(gsd_m) and gsd_m > 0):
        raise ParamError(f"mosaic cell size must be a finite number > 0 m, got {gsd_m!r}")
    if len(images) != len(poses) or not images:
        raise ParamError(f"expected one pose per photo, got {len(poses)} for {len(images)}")
    h_px, w_px = images[0].shape[:2]
    proc = intrinsics.scaled(w_px / intrinsics.width_px)
    if bounds_m is None:
        b = np.array([Camera(intrinsics, p).footprint().bounds for p in poses])
        bounds_m = (
            float(b[:, 0].min()),
            float(b[:, 1].min()),
            float(b[:, 2].max()),
            float(b[:, 3].max()),
        )
    x0, y0, x1, y1 = bounds_m
    W = max(round((x1 - x0) / gsd_m), 1)
    H = max(round((y1 - y0) / gsd_m), 1)
    canvas = np.zeros((H, W, 3), dtype=np.uint8)
    best = np.zeros((H, W), dtype=np.float32)
    for img, pose in zip(images, poses, strict=True):
        fb = Camera(intrinsics, pose).footprint().bounds
        c0 = max(int((fb[0] - x0) / gsd_m), 0)
        c1 = min(math.ceil((fb[2] - x0) / gsd_m), W)
        r0 = max(int((y1 - fb[3]) / gsd_m), 0)
        r1 = min(math.ceil((y1 - fb[1]) / gsd_m), H)
        if c1 <= c0 or r1 <= r0:
            continue
        u, v = _pixel_maps(proc, pose, (x0, y1), gsd_m, (c0, c1, r0, r1))
        # Distance to the image border, as a share of the half-size: 1 at the centre.
        score = np.minimum(
            np.minimum(u, w_px - u) / (w_px / 2), np.minimum(v, h_px - v) / (h_px / 2)
        )
        score = np.where(np.isfinite(score), score, -1.0).astype(np.float32)
        # cv2.remap samples with pixel centres on integers.
        warped = cv2.remap(img, u - 0.5, v - 0.5, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        win_best = best[r0:r1, c0:c1]
        take = score > win_best
        canvas[r0:r1, c0:c1][take] = warped[take]
        win_best[take] = score[take]
    return canvas, bounds_m


def consistency_summary(values_m: FloatArray) -> dict[str, float]:
    """Median, 90th percentile, mean and count of consistency distances."""
    if len(values_m) == 0:
        return {"median_m": math.nan, "p90_m": math.nan, "mean_m": math.nan, "n": 0}
    return {
        "median_m": float(np.median(values_m)),
        "p90_m": float(np.percentile(values_m, 90)),
        "mean_m": float(np.mean(values_m)),
        "n": len(values_m),
    }


def photo_consistency(al: PhotoAlignment) -> dict[str, dict[str, float]]:
    """The consistency of ours, of DirectGeoRef (resolved track heading) and of the raw track.

    ``direct`` is DirectGeoRef: GPS, EXIF height and the track heading with the 180 degree
    ambiguity resolved by the images; ``direct_track_only`` uses the track heading as is.
    """
    track = [
        Pose(p.x_m, p.y_m, p.h_m, float(a))
        for p, a in zip(al.direct_poses, al.headings.track_rad, strict=True)
    ]
    return {
        "ours": consistency_summary(consistency_m(al.pairs, al.intrinsics, al.poses)),
        "direct": consistency_summary(
            consistency_m(al.pairs, al.direct_intrinsics, al.direct_poses)
        ),
        "direct_track_only": consistency_summary(
            consistency_m(al.pairs, al.direct_intrinsics, track)
        ),
    }


#: The ``method`` of a photo set's rows in frames.csv.
PHOTO_METHOD = "photos"


def photo_frames_table(al: PhotoAlignment) -> FramesTable:
    """One row per photo (``frame_idx`` is its index in time order): pose, H, footprint."""
    n = len(al.photos)
    return FramesTable(
        frame_idx=np.arange(n, dtype=np.int64),
        t=al.photos.t,
        x_m=np.array([p.x_m for p in al.poses], dtype=np.float64),
        y_m=np.array([p.y_m for p in al.poses], dtype=np.float64),
        h_m=np.array([p.h_m for p in al.poses], dtype=np.float64),
        yaw_rad=np.array([p.yaw_rad for p in al.poses], dtype=np.float64),
        H_img_to_world=al.H_img_to_world(),
        footprint=np.array(
            [Camera(al.intrinsics, p).footprint(samples_per_side=4) for p in al.poses],
            dtype=object,
        ),
        align_quality=al.quality,
        align_reason=np.array(al.reason, dtype=object),
        method=np.full(n, PHOTO_METHOD, dtype=object),
    )


def write_photo_outputs(al: PhotoAlignment, out_dir: Path, gsd_m: float = 0.2) -> dict[str, Any]:
    """Write frames.csv, consistency.json and the two mosaics; return the JSON's content.

    frames.csv is :meth:`FramesTable.write_csv`'s (row ``k`` is photo ``files[k]`` of
    consistency.json).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    photo_frames_table(al).write_csv(out_dir / "frames.csv")
    ours, bounds = render_mosaic(al.photos.images, al.intrinsics, al.poses, gsd_m)
    direct, _ = render_mosaic(
        al.photos.images, al.direct_intrinsics, al.direct_poses, gsd_m, bounds
    )
    name = al.photos.root.name or str(al.photos.root)
    n = len(al.photos)
    ours = annotate_mosaic(ours, gsd_m, f"{name}, {n} photos: ours (matches, joint refinement)")
    direct = annotate_mosaic(direct, gsd_m, f"{name}, {n} photos: direct georeferencing")
    cv2.imwrite(str(out_dir / "mosaic_ours.png"), ours)
    cv2.imwrite(str(out_dir / "mosaic_direct.png"), direct)
    r = al.photos.region
    report: dict[str, Any] = {
        "photos": str(al.photos.root),
        "n_photos": len(al.photos),
        "files": list(al.photos.files),
        "n_pairs": len(al.pairs),
        "region": {"name": r.name, "anchor_lon": r.anchor_lon, "anchor_lat": r.anchor_lat},
        "consistency": photo_consistency(al),
        "fx_px_nominal": al.photos.intrinsics.fx,
        "fx_scale_from_matches": al.fx_scale,
        "distortion_opencv": al.intrinsics.dist.tolist(),
        "rms_residual_px": al.rms_px,
        "processing_width_px": int(al.photos.images[0].shape[1]),
        "headings_deg": {
            "track": np.degrees(al.headings.track_rad).round(2).tolist(),
            "image": np.degrees(al.headings.image_rad).round(2).tolist(),
            "flipped": al.headings.flipped.tolist(),
            "from_track": al.headings.from_track.tolist(),
            "refined": [round(math.degrees(p.yaw_rad), 2) for p in al.poses],
        },
        "mosaic": {
            "gsd_m": gsd_m,
            "bounds_m": list(bounds),
            "ours": "mosaic_ours.png",
            "direct": "mosaic_direct.png",
        },
    }
    (out_dir / "consistency.json").write_text(json.dumps(report, indent=2), encoding="utf-8")
    return report


_FONT = cv2.FONT_HERSHEY_SIMPLEX
_WHITE = (255, 255, 255)
_BLACK = (0, 0, 0)


def nice_length_m(max_m: float) -> float:
    """The longest 1, 2 or 5 times a power of ten metres that is at most ``max_m``.

    Examples
    --------
    >>> nice_length_m(73.0), nice_length_m(0.3), nice_length_m(200.0)
    (50.0, 0.2, 200.0)
    """
    if not (math.isfinite(max_m) and max_m > 0):
        raise ParamError(f"expected a scale-bar length > 0 m, got {max_m!r}")
    k = 10.0 ** math.floor(math.log10(max_m))
    # Rounded, so that 0.2 comes out as 0.2 and not 0.20000000000000001.
    return next(float(f"{m * k:.12g}") for m in (5, 2, 1) if m * k <= max_m * (1 + 1e-12))


def scale_bar_px(width_px: int, gsd_m: float) -> tuple[float, int]:
    """The scale bar of a ``width_px`` raster: a round length near a quarter of it, in px."""
    length_m = nice_length_m(width_px * gsd_m / 4)
    return length_m, round(length_m / gsd_m)


def annotate_mosaic(image: Image, gsd_m: float, title: str) -> Image:
    """A copy of a north-up mosaic with a title (top left), a scale bar (bottom left)
    and a north arrow (top right), each in white on a black box.

    The bar is a white rectangle exactly :func:`scale_bar_px` pixels long, labelled in
    metres; the raster's size and ground geometry do not change.
    """
    if image.ndim != 3 or image.shape[2] != 3:
        raise ParamError(f"expected a (H, W, 3) mosaic, got shape {image.shape}")
    out = image.copy()
    h, w = out.shape[:2]
    size = max(0.4, min(w, h) / 900)  # font scale: readable on 500 px and 5000 px
    thick = max(1, round(2 * size))
    pad = max(4, round(8 * size))

    # Title.
    (tw, th), base = cv2.getTextSize(title, _FONT, size, thick)
    band = th + base + 2 * pad
    cv2.rectangle(out, (0, 0), (min(w - 1, tw + 2 * pad), band), _BLACK, -1)
    cv2.putText(out, title, (pad, pad + th), _FONT, size, _WHITE, thick, cv2.LINE_AA)

    # Scale bar.
    length_m, bar_px = scale_bar_px(w, gsd_m)
    label = f"{length_m:g} m"
    (lw, lh), lbase = cv2.getTextSize(label, _FONT, size, thick)
    bar_h = max(3, round(6 * size))
    x0, y1 = 2 * pad, h - 2 * pad
    y0 = y1 - bar_h
    box = (x0 - pad, y0 - lh - lbase - 2 * pad, x0 + max(bar_px, lw) + pad, y1 + pad)
    cv2.rectangle(out, box[:2], box[2:], _BLACK, -1)
    out[y0:y1, x0 : x0 + bar_px] = _WHITE
    cv2.putText(out, label, (x0, y0 - pad), _FONT, size, _WHITE, thick, cv2.LINE_AA)

    # North arrow (the mosaic is north up), below the title so a long title stays whole.
    (nw, nh), _ = cv2.getTextSize("N", _FONT, size, thick)
    arrow = 4 * nh
    ax = w - 2 * pad - nw // 2
    y_n = band + pad + nh
    top = y_n + 2 * pad
    cv2.rectangle(out, (ax - nw // 2 - 2 * pad, band + 1), (w - 1, top + arrow + pad), _BLACK, -1)
    cv2.putText(out, "N", (ax - nw // 2, y_n), _FONT, size, _WHITE, thick, cv2.LINE_AA)
    cv2.arrowedLine(out, (ax, top + arrow), (ax, top), _WHITE, thick, cv2.LINE_AA, tipLength=0.35)
    return out


#: The pixel maps are computed on every ``_MAP_STEP``-th raster cell and interpolated
#: between: the maps are smooth, and the exact projection of every cell dominates the time.
_MAP_STEP = 8


def _pixel_maps(
    proc: Intrinsics,
    pose: Pose,
    origin_m: tuple[float, float],
    gsd_m: float,
    window: tuple[int, int, int, int],
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """Photo pixels (u, v) of raster cells ``[r0:r1, c0:c1]`` (cell centres)."""
    c0, c1, r0, r1 = window
    s = _MAP_STEP
    cc = np.arange(c0, c1 + s, s, dtype=np.float64)
    rr = np.arange(r0, r1 + s, s, dtype=np.float64)
    cols, rows = np.meshgrid(cc, rr)
    gx = origin_m[0] + (cols.ravel() + 0.5) * gsd_m
    gy = origin_m[1] - (rows.ravel() + 0.5) * gsd_m
    uv = Camera(proc, pose).ground_to_pixel(np.column_stack([gx, gy]))
    # Bilinear interpolation between the nodes: cell c0 + j sits at node j / s.
    mx, my = np.meshgrid(
        np.arange(c1 - c0, dtype=np.float32) / s, np.arange(r1 - r0, dtype=np.float32) / s
    )
    out = [
        cv2.remap(uv[:, k].reshape(rows.shape).astype(np.float32), mx, my, cv2.INTER_LINEAR)
        for k in range(2)
    ]
    return np.asarray(out[0], dtype=np.float32), np.asarray(out[1], dtype=np.float32)
