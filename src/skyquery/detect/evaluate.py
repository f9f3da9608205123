"""Detection accuracy: AP with centre-distance matching in metres, and box AP.

Both follow COCO's protocol: within each frame, detections are taken highest score first
and each is matched to the best unmatched truth (the nearest centre within ``max_dist_m``,
or the box of highest IoU at or above ``iou``); over all frames, detections are ranked by
score, and precision is made monotone and read at the 101 recall levels 0, 0.01, …, 1
(recall levels beyond the largest reached count as precision 0). The box AP equals
pycocotools' AP at one IoU threshold with every area and no cap on detections (a test
checks it).

Truths marked ``ignore`` (an object the scoring masks out, e.g. a car baked into an
orthophoto) are matched like the others, but neither they nor a detection matched to them
count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skyquery.arrays import BoolArray, FloatArray, IntArray
from skyquery.errors import ParamError

#: COCO's recall levels.
RECALL_LEVELS = np.linspace(0.0, 1.0, 101)


@dataclass(frozen=True)
class APResult:
    """An AP and the counts behind it."""

    ap: float
    n_truth: int
    n_detections: int
    true_positives: int

    @property
    def recall(self) -> float:
        """True positives over truths (at the lowest score kept)."""
        return self.true_positives / self.n_truth if self.n_truth else float("nan")

    @property
    def precision(self) -> float:
        """True positives over detections (at the lowest score kept)."""
        return self.true_positives / self.n_detections if self.n_detections else float("nan")


def average_precision(score: FloatArray, tp: BoolArray, n_truth: int) -> float:
    """COCO's 101-point interpolated AP of ranked detections (``tp``: matched or not)."""
    if n_truth == 0:
        return float("nan")
    if len(score) == 0:
        return 0.0
    order = np.argsort(-np.asarray(score), kind="mergesort")
    t = np.asarray(tp, dtype=bool)[order]
    tps = np.cumsum(t)
    fps = np.cumsum(~t)
    rec = tps / n_truth
    prec = tps / np.maximum(tps + fps, np.finfo(np.float64).eps)
    prec = np.maximum.accumulate(prec[::-1])[::-1]
    idx = np.searchsorted(rec, RECALL_LEVELS, side="left")
    q = np.where(idx < len(prec), prec[np.minimum(idx, len(prec) - 1)], 0.0)
    return float(np.mean(q))


def _check(name: str, n: int, *arrays: np.ndarray) -> None:
    for a in arrays:
        if len(a) != n:
            raise ParamError(f"{name}: expected columns of one length {n}, got {len(a)}")


def _match(
    pred_frame: IntArray, pred_score: FloatArray, true_frame: IntArray,
    cost_fn: object, accept: object, n_true: int,
) -> tuple[IntArray, IntArray]:  # fmt: skip
    """Greedy per-frame matching; returns the truth index of each detection (-1 for none)."""
    match = np.full(len(pred_frame), -1, dtype=np.int64)
    frames = np.union1d(np.unique(pred_frame), np.unique(true_frame))
    for f in frames:
        pi = np.flatnonzero(pred_frame == f)
        ti = np.flatnonzero(true_frame == f)
        if len(pi) == 0 or len(ti) == 0:
            continue
        pi = pi[np.argsort(-pred_score[pi], kind="mergesort")]
        quality = cost_fn(pi, ti)  # type: ignore[operator]  # (P, T), larger is better
        used = np.zeros(len(ti), dtype=bool)
        for r, p in enumerate(pi):
            q = np.where(used | ~accept(quality[r]), -np.inf, quality[r])  # type: ignore[operator]
            k = int(np.argmax(q))
            if np.isfinite(q[k]):
                used[k] = True
                match[p] = ti[k]
    return match, np.zeros(n_true, dtype=np.int64)


def _result(pred_score: FloatArray, match: IntArray, ignore: BoolArray) -> APResult:
    matched_ignored = (match >= 0) & ignore[np.maximum(match, 0)]
    keep = ~matched_ignored
    tp = (match >= 0)[keep]
    n_truth = int((~ignore).sum())
    return APResult(
        average_precision(pred_score[keep], tp, n_truth), n_truth, int(keep.sum()), int(tp.sum())
    )


def centre_ap(
    pred_frame: IntArray,
    pred_xy_m: FloatArray,
    pred_score: FloatArray,
    true_frame: IntArray,
    true_xy_m: FloatArray,
    *,
    max_dist_m: float = 1.0,
    ignore: BoolArray | None = None,
) -> APResult:
    """AP where a detection hits a truth whose centre is within ``max_dist_m`` metres."""
    if not max_dist_m > 0:
        raise ParamError(f"expected max_dist_m > 0, got {max_dist_m!r}")
    pf, ps = np.asarray(pred_frame), np.asarray(pred_score, dtype=np.float64)
    pxy, txy = (
        np.asarray(pred_xy_m, np.float64).reshape(-1, 2),
        np.asarray(true_xy_m, np.float64).reshape(-1, 2),
    )
    tf = np.asarray(true_frame)
    _check("detections", len(pf), ps, pxy)
    _check("truth", len(tf), txy)
    ign = np.zeros(len(tf), bool) if ignore is None else np.asarray(ignore, bool)

    def quality(pi: IntArray, ti: IntArray) -> FloatArray:
        d = np.linalg.norm(pxy[pi][:, None, :] - txy[ti][None, :, :], axis=2)
        return -d

    match, _ = _match(pf, ps, tf, quality, lambda q: q >= -max_dist_m, len(tf))
    return _result(ps, match, ign)


def box_iou(a: FloatArray, b: FloatArray) -> FloatArray:
    """IoU (P, T) of axis-aligned boxes ``x0, y0, x1, y1``."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    ix = np.clip(
        np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None
    )
    iy = np.clip(
        np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None
    )
    inter = ix * iy
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(union > 0, inter / union, 0.0)


def box_ap(
    pred_frame: IntArray,
    pred_xyxy: FloatArray,
    pred_score: FloatArray,
    true_frame: IntArray,
    true_xyxy: FloatArray,
    *,
    iou: float = 0.5,
    ignore: BoolArray | None = None,
) -> APResult:
    """AP where a detection hits a truth box with IoU of at least ``iou``."""
    if not 0 < iou <= 1:
        raise ParamError(f"expected iou in (0, 1], got {iou!r}")
    pf, ps = np.asarray(pred_frame), np.asarray(pred_score, dtype=np.float64)
    pb, tb = (
        np.asarray(pred_xyxy, np.float64).reshape(-1, 4),
        np.asarray(true_xyxy, np.float64).reshape(-1, 4),
    )
    tf = np.asarray(true_frame)
    _check("detections", len(pf), ps, pb)
    _check("truth", len(tf), tb)
    ign = np.zeros(len(tf), bool) if ignore is None else np.asarray(ignore, bool)

    def quality(pi: IntArray, ti: IntArray) -> FloatArray:
        return box_iou(pb[pi], tb[ti])

    # pycocotools accepts IoU >= threshold (its test is iou < t - 1e-10 to skip).
    match, _ = _match(pf, ps, tf, quality, lambda q: q >= iou - 1e-10, len(tf))
    return _result(ps, match, ign)
