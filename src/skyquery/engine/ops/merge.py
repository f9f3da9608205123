"""Merge (S → S): join sequences of the same stationary object seen at different times.

The paper's iterative algorithm: sequences arrive in order of their start time; each new
sequence ``s2`` merges into an existing output sequence ``s1`` when all four conditions hold,
with ``d1`` the last detection of ``s1`` and ``d2`` the first of ``s2``:

1. the boxes of ``d1`` and ``d2`` overlap (IoU at least ``min_iou``);
2. ``d2`` does not precede ``d1``;
3. the place of ``d1`` was **not** visible (its box wholly inside a frame's footprint) in
   any frame taken after ``d1`` and before ``d2``, leaving out frames within ``guard_s`` of
   either (a tracker reports a track a few frames after the object appears, and loses it a
   frame or so after it leaves);
4. the image crops of ``d1`` and ``d2`` are similar: SSIM at least ``ssim_threshold``
   (scikit-image), on grey crops resized to ``crop_px`` squares. When the run context has no
   crop provider, or a crop is missing, this condition is skipped: the other three decide.

Among several candidates, ``s2`` joins the one with the latest ``d1`` (then the largest IoU).
A merged sequence keeps the id of ``s1``. Batches must arrive in time order for the result
to equal one batch over all flights.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np
import numpy.typing as npt
import shapely

from skyquery.engine.context import BatchContext
from skyquery.engine.frames import Detections, Footprints, Sequences
from skyquery.engine.registry import Operator, operator, param
from skyquery.errors import ParamError

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class MergeParams:
    """Thresholds of the merge conditions (see the module docstring)."""

    min_iou: Annotated[float, param("number", doc="least IoU of the last and first boxes")] = 0.1
    ssim_threshold: Annotated[float, param("number", doc="least SSIM of the two crops")] = 0.5
    guard_s: Annotated[
        float, param("number", doc="seconds next to either detection not checked")
    ] = 2.0
    crop_px: Annotated[int, param("int", doc="side of the square crops compared by SSIM")] = 32

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_iou <= 1.0:
            raise ParamError(f"min_iou must be in [0, 1], got {self.min_iou!r}")
        if not -1.0 <= self.ssim_threshold <= 1.0:
            raise ParamError(f"ssim_threshold must be in [-1, 1], got {self.ssim_threshold!r}")
        if not (np.isfinite(self.guard_s) and self.guard_s >= 0):
            raise ParamError(f"guard_s must be a finite number >= 0, got {self.guard_s!r}")
        if not (isinstance(self.crop_px, int) and self.crop_px >= 7):
            raise ParamError(f"crop_px must be an integer >= 7, got {self.crop_px!r}")


def _iou(box: FloatArray, boxes: FloatArray) -> FloatArray:
    ix = np.minimum(box[2], boxes[:, 2]) - np.maximum(box[0], boxes[:, 0])
    iy = np.minimum(box[3], boxes[:, 3]) - np.maximum(box[1], boxes[:, 1])
    inter = np.clip(ix, 0, None) * np.clip(iy, 0, None)
    area = (box[2] - box[0]) * (box[3] - box[1])
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        out = inter / (area + areas - inter)
    return np.nan_to_num(out, nan=0.0)


class _Visibility:
    """Answers "was this box wholly visible in some frame between two times?"."""

    def __init__(self, foot: Footprints) -> None:
        order = np.argsort(foot.t, kind="stable")
        self.t = foot.t[order]
        self.poly = foot.polygon[order]
        self.bounds = shapely.bounds(self.poly) if len(order) else np.zeros((0, 4))

    def seen(self, box: FloatArray, t0: float, t1: float) -> bool:
        a, b = np.searchsorted(self.t, [t0, t1], side="left")
        if b <= a:
            return False
        bb = self.bounds[a:b]
        cand = (
            (bb[:, 0] <= box[0])
            & (bb[:, 1] <= box[1])
            & (bb[:, 2] >= box[2])
            & (bb[:, 3] >= box[3])
        )
        if not cand.any():
            return False
        polys = self.poly[a:b][cand]
        inside = np.ones(len(polys), bool)
        for x, y in ((box[0], box[1]), (box[2], box[1]), (box[2], box[3]), (box[0], box[3])):
            inside &= shapely.intersects_xy(polys, x, y)
        return bool(inside.any())


def _similar(ctx: BatchContext, d: Detections, a: int, b: int, p: MergeParams) -> bool:
    """SSIM of the crops of pool rows ``a`` and ``b`` >= threshold (True without crops)."""
    provider = ctx.crops
    if provider is None:
        return True
    crops = []
    for k in (a, b):
        box = (float(d.xmin_px[k]), float(d.ymin_px[k]), float(d.xmax_px[k]), float(d.ymax_px[k]))
        if not np.all(np.isfinite(box)):
            return True
        c = provider.crop(str(d.flight_id[k]), int(d.frame_idx[k]), box)
        if c is None or c.size == 0:
            return True
        crops.append(c)
    from skimage.metrics import structural_similarity
    from skimage.transform import resize

    grey = []
    for c in crops:
        g = np.asarray(c, dtype=np.float64)
        if g.ndim == 3:
            g = g[..., :3].mean(axis=2)
        grey.append(resize(g / 255.0, (p.crop_px, p.crop_px), anti_aliasing=True))
    score = structural_similarity(grey[0], grey[1], data_range=1.0)
    return bool(score >= p.ssim_threshold)


@operator("Merge")
class Merge(Operator[MergeParams]):
    """Merge sequences of one stationary object seen at different times into one.

    A new sequence joins an earlier one when their last/first boxes overlap, the time order
    is right, the place was not visible in any frame in between, and the crops look alike
    (SSIM; skipped without crops). The merged sequence keeps the earlier id.

    Example: ``parked = Select(Merge(stopped), duration > 120)``.
    """

    inputs = (Sequences,)
    output = Sequences
    params_type = MergeParams
    mode = "stateful"

    def update(self, ctx: BatchContext, previous: Sequences | None, new: Sequences) -> Sequences:
        """Fold the new sequences, in start-time order, into the previous merged ones."""
        p = self.params
        prev = previous if previous is not None else Sequences.empty()
        pool = Detections.concat([prev.detections, new.detections])
        base = len(prev.detections)
        # Output sequences so far: id, pool row of the last detection.
        out_id = list(prev.id.tolist())
        last_row = list(prev.last.tolist())
        labels = [np.repeat(prev.id, prev.length)]
        index = [prev.members]
        vis = _Visibility(ctx.all_footprints())
        boxes = np.column_stack([pool.xmin_m, pool.ymin_m, pool.xmax_m, pool.ymax_m])
        order = np.lexsort((new.id, new.start_t))
        first_new = new.first + base
        last_new = new.last + base
        seq_label = new.id.copy()
        for k in order.tolist():
            d2 = int(first_new[k])
            target = None
            if out_id:
                rows = np.asarray(last_row, dtype=np.int64)
                iou = _iou(boxes[d2], boxes[rows])
                ok = (iou >= p.min_iou) & (iou > 0) & (pool.t[rows] <= pool.t[d2])
                cand = np.flatnonzero(ok)
                cand = cand[np.lexsort((-iou[cand], -pool.t[rows[cand]]))]
                for c in cand.tolist():
                    d1 = int(rows[c])
                    t0, t1 = pool.t[d1] + p.guard_s, pool.t[d2] - p.guard_s
                    if vis.seen(boxes[d1], t0, t1):
                        continue
                    if not _similar(ctx, pool, d1, d2, p):
                        continue
                    target = c
                    break
            if target is None:
                out_id.append(int(new.id[k]))
                last_row.append(int(last_new[k]))
            else:
                seq_label[k] = out_id[target]
                last_row[target] = int(last_new[k])
        labels.append(np.repeat(seq_label, new.length))
        index.append(new.members + base)
        return Sequences.from_labels(np.concatenate(labels), np.concatenate(index), pool)
