"""Diagnostics of the detector's input: how well a stack's older frames line up with I_j.

A change-aware model learns from the differences between I_j and the warped I_{j-dt} and
I_k; where the warp is off, the static background shows as change everywhere, and the
model has to learn to distrust the older frames (it then does worse than the single-frame
ablation). :func:`misalignment_px` measures what is left: the largest displacement of a
frame corner that image registration (:func:`~skyquery.detect.stack.refine_warp`) would
still apply to each older frame of a stack. :func:`stack_sheet` draws crops of stacks
side by side (I_j, I_{j-dt}, I_k, and I_{j-dt} - I_j) to look at.

Usage (a flight's stacks with the alignment's poses, without and with refinement)::

    from skyquery.detect.diagnose import flight_misalignment
    flight_misalignment("flights/f1", m_per_px=0.08, refine=False)
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from skyquery.arrays import FloatArray, Image
from skyquery.detect.stack import Stack, StackParams, apply_h, refine_warp


def misalignment_px(stack: Stack) -> tuple[float, float]:
    """Residual misalignment (processing pixels) of a stack's I_{j-dt} and I_k with I_j.

    NaN for a 3-channel stack's missing frames, or where registration finds nothing.
    """
    img = stack.image
    if img.shape[2] != 9:
        return float("nan"), float("nan")
    cur = np.ascontiguousarray(img[..., 0:3])
    h, w = cur.shape[:2]
    corners = np.array([[0, 0], [w, 0], [0, h], [w, h]], np.float64)
    out = []
    for k in (3, 6):
        older = np.ascontiguousarray(img[..., k : k + 3])
        M = refine_warp(cur, older, np.eye(3))
        out.append(float(np.hypot(*(apply_h(M, corners) - corners).T).max()))
    return out[0], out[1]


def flight_misalignment(
    flight_dir: str | Path,
    m_per_px: float,
    *,
    refine: bool,
    poses: str = "fast",
    every: int = 10,
) -> FloatArray:
    """(N, 2) :func:`misalignment_px` of every ``every``-th stack of a flight."""
    from skyquery.detect.data import flight_frames
    from skyquery.detect.stack import stacks
    from skyquery.detect.train import flight_poses
    from skyquery.flight.io import read_flight_dir

    fd = read_flight_dir(flight_dir)
    H_of = flight_poses(flight_dir, poses)
    rows = [
        misalignment_px(s)
        for k, s in enumerate(stacks(flight_frames(fd, H_of), StackParams(m_per_px, refine=refine)))
        if k % every == every - 1
    ]
    return np.array(rows, dtype=np.float64).reshape(-1, 2)


def stack_sheet(
    items: Sequence[tuple[Image, FloatArray]], path: str | Path, half_px: int = 24, zoom: int = 3
) -> Path:
    """A PNG of crops around centres: one row per centre, columns I_j, I_{j-dt}, I_k and
    I_{j-dt} - I_j (grey is no change). ``items`` are (9-channel stack image, (N, 2) centres)."""
    rows = []
    n = 2 * half_px
    for img, centres in items:
        for cx, cy in np.asarray(centres, np.float64).reshape(-1, 2):
            x0, y0 = round(cx) - half_px, round(cy) - half_px
            if x0 < 0 or y0 < 0 or x0 + n > img.shape[1] or y0 + n > img.shape[0]:
                continue
            c = img[y0 : y0 + n, x0 : x0 + n]
            diff = np.clip(128 + c[..., 3:6].astype(np.int16) - c[..., 0:3], 0, 255)
            tiles = [c[..., 0:3], c[..., 3:6], c[..., 6:9], diff.astype(np.uint8)]
            side = n * zoom
            rows.append(np.concatenate(
                [cv2.resize(np.ascontiguousarray(t), (side, side), interpolation=cv2.INTER_NEAREST)
                 for t in tiles], axis=1,
            ))  # fmt: skip
    p = Path(path)
    if rows:
        cv2.imwrite(str(p), np.concatenate(rows, axis=0))
    return p
