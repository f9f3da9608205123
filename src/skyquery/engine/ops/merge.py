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
from typing import Annotated, Any

import numpy as np
import numpy.typing as npt
import shapely

from skyquery.arrays import FloatArray, IntArray
from skyquery.engine.context import BatchContext
from skyquery.engine.dataframes import Detections, Footprints, Sequences
from skyquery.engine.registry import Operator, operator, param
from skyquery.engine.track.batch import overlap_pairs_2d
from skyquery.errors import ParamError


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


class _Visibility:
    """Answers "was this box wholly visible in some frame between two times?", for many
    boxes at once.

    Frames are sorted by time and grouped in blocks of :attr:`BLOCK`; a box can only be
    inside a frame's footprint when it is inside the block's union bounding box, so most of
    a long time window is ruled out block by block, and only the frames of the remaining
    blocks get the exact test (bounding box, then the four corners in the polygon).
    """

    BLOCK = 64
    #: In :meth:`seen_many`, every PROBE-th candidate frame of a box is tested first.
    PROBE = 16
    #: Most (query, block) rows expanded at once, to bound memory.
    CHUNK = 2_000_000

    def __init__(self, foot: Footprints) -> None:
        order = np.argsort(foot.t, kind="stable")
        self.t = foot.t[order]
        self.poly = foot.polygon[order]
        self.bounds = shapely.bounds(self.poly) if len(order) else np.zeros((0, 4))
        n = len(order)
        starts = np.arange(0, n, self.BLOCK)
        if n:
            bb = self.bounds
            self.block = np.column_stack(
                [
                    np.minimum.reduceat(bb[:, 0], starts),
                    np.minimum.reduceat(bb[:, 1], starts),
                    np.maximum.reduceat(bb[:, 2], starts),
                    np.maximum.reduceat(bb[:, 3], starts),
                ]
            )
        else:
            self.block = np.zeros((0, 4))

    def seen(self, box: FloatArray, t0: float, t1: float) -> bool:
        """One query (see :meth:`seen_many`), on slices of the sorted frames: the merge
        loop asks many single queries, so this path avoids the batched gathers."""
        a = int(np.searchsorted(self.t, t0, side="left"))
        b = int(np.searchsorted(self.t, t1, side="left"))
        if b <= a:
            return False
        x0, y0, x1, y1 = (float(v) for v in box)
        B = self.BLOCK
        k0 = a // B
        bb = self.block[k0 : (b - 1) // B + 1]
        ok = (bb[:, 0] <= x0) & (bb[:, 1] <= y0) & (bb[:, 2] >= x1) & (bb[:, 3] >= y1)
        for k in (np.flatnonzero(ok) + k0).tolist():
            f0, f1 = max(k * B, a), min(k * B + B, b)
            fb = self.bounds[f0:f1]
            okf = (fb[:, 0] <= x0) & (fb[:, 1] <= y0) & (fb[:, 2] >= x1) & (fb[:, 3] >= y1)
            if not okf.any():
                continue
            polys = self.poly[f0:f1][okf]
            inside = np.ones(len(polys), bool)
            for xc, yc in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)):
                inside &= shapely.intersects_xy(polys, xc, yc)
            if inside.any():
                return True
        return False

    def seen_many(self, boxes: FloatArray, t0: FloatArray, t1: FloatArray) -> npt.NDArray[np.bool_]:
        """Per query, whether a frame with ``t0 <= t < t1`` holds the box wholly."""
        out = np.zeros(len(boxes), bool)
        if len(boxes) == 0 or len(self.t) == 0:
            return out
        a = np.searchsorted(self.t, t0, side="left")
        b = np.searchsorted(self.t, t1, side="left")
        live = np.flatnonzero(b > a)
        B = self.BLOCK
        n_blocks = ((b[live] - 1) // B) - (a[live] // B) + 1
        cum = np.cumsum(n_blocks)
        lo = 0
        while lo < len(live):
            hi = int(np.searchsorted(cum, (cum[lo - 1] if lo else 0) + self.CHUNK, "right"))
            hi = max(hi, lo + 1)
            q = live[lo:hi]
            out[q] = self._chunk(boxes[q], a[q], b[q], n_blocks[lo:hi])
            lo = hi
        return out

    def _chunk(
        self, boxes: FloatArray, a: IntArray, b: IntArray, n_blocks: IntArray
    ) -> npt.NDArray[np.bool_]:
        B = self.BLOCK
        qi = np.repeat(np.arange(len(boxes)), n_blocks)
        blk = np.repeat(a // B, n_blocks) + (
            np.arange(len(qi)) - np.repeat(np.cumsum(n_blocks) - n_blocks, n_blocks)
        )
        bb, bx = self.block[blk], boxes[qi]
        ok = (bb[:, 0] <= bx[:, 0]) & (bb[:, 1] <= bx[:, 1]) & (bb[:, 2] >= bx[:, 2])
        ok &= bb[:, 3] >= bx[:, 3]
        qi, blk = qi[ok], blk[ok]
        f0 = np.maximum(blk * B, a[qi])
        f1 = np.minimum(blk * B + B, b[qi])
        cnt = np.maximum(f1 - f0, 0)
        qf = np.repeat(qi, cnt)
        fr = np.repeat(f0, cnt) + (np.arange(len(qf)) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        fb, bx = self.bounds[fr], boxes[qf]
        ok = (fb[:, 0] <= bx[:, 0]) & (fb[:, 1] <= bx[:, 1]) & (fb[:, 2] >= bx[:, 2])
        ok &= fb[:, 3] >= bx[:, 3]
        qf, fr, bx = qf[ok], fr[ok], bx[ok]
        hit = np.zeros(len(boxes), bool)
        if len(qf) == 0:
            return hit
        # A box seen at all is mostly seen in many frames of its window: every PROBE-th
        # candidate frame of each box is tested first, and the other frames only of the
        # boxes that these did not show (qf is ascending).
        starts = np.flatnonzero(np.append(True, qf[1:] != qf[:-1]))
        rank = np.arange(len(qf)) - np.repeat(starts, np.diff(np.append(starts, len(qf))))
        probe = rank % self.PROBE == 0
        for sel in (np.flatnonzero(probe), None):
            if sel is None:
                sel = np.flatnonzero(~probe & ~hit[qf])
            hit[qf[sel[self._inside(fr[sel], bx[sel])]]] = True
        return hit

    def _inside(self, fr: IntArray, bx: FloatArray) -> npt.NDArray[np.bool_]:
        """Whether box ``k`` lies wholly in the footprint of frame ``fr[k]`` (its four
        corners, each tested only where the earlier ones were inside)."""
        inside = np.zeros(len(fr), bool)
        pos = np.arange(len(fr))
        for xc, yc in ((0, 1), (2, 1), (2, 3), (0, 3)):
            pos = pos[shapely.intersects_xy(self.poly[fr[pos]], bx[pos, xc], bx[pos, yc])]
        inside[pos] = True
        return inside


class _GrowingPool:
    """Merge's detections pool, grown in place from batch to batch.

    Merge's output pool is its previous pool followed by the new detections. Copying the
    whole pool for every new flight costs time proportional to all the data so far, so
    the columns live in buffers with spare room (capacity grows by :attr:`GROWTH`), and
    the pool handed out is a view of their first rows: appending writes only the new rows,
    beyond every view already handed out, so no earlier view changes. It appends in place
    only when ``prev`` is the very view it last handed out (and the columns match);
    otherwise it copies, as ``Detections.concat`` does.

    The capacity doubles when it runs out, so a pool of ``n`` rows has been copied fewer
    than ``n`` rows in all, and the batch that doubles it copies the pool once. The room
    not yet written costs address space only: the memory pages of a large ``np.empty`` are
    touched when the rows are written.
    """

    GROWTH = 2.0

    def __init__(self) -> None:
        self.bufs: dict[str, npt.NDArray[Any]] = {}
        self.extra: tuple[str, ...] = ()
        self.n = 0
        self.view: Detections | None = None

    def extend(self, prev: Detections, new: Detections) -> Detections:
        """The rows of ``prev`` then ``new`` (the columns all parts have, as concat)."""
        names = [n for n, _ in Detections._COLUMNS]
        extra = tuple(k for k in prev.extra if k in new.extra)

        def cols(d: Detections) -> dict[str, npt.NDArray[Any]]:
            return {k: getattr(d, k) for k in names} | {k: d.extra[k] for k in extra}

        old_c, new_c = cols(prev), cols(new)
        dtypes = {k: np.result_type(old_c[k], new_c[k]) for k in old_c}
        total = len(prev) + len(new)
        in_place = (
            prev is self.view
            and extra == self.extra
            and len(prev) == self.n
            and total <= len(self.bufs["id"])
            and all(self.bufs[k].dtype == dt for k, dt in dtypes.items())
        )
        if not in_place:
            cap = max(int(total * self.GROWTH), 16)
            self.bufs = {}
            for k, v in old_c.items():
                self.bufs[k] = np.empty(cap, dtype=dtypes[k])
                self.bufs[k][: len(prev)] = v
            self.extra, self.n = extra, len(prev)
        for k, v in new_c.items():
            self.bufs[k][self.n : total] = v
        self.n = total
        self.view = Detections(
            **{k: self.bufs[k][:total] for k in names},
            extra={k: self.bufs[k][:total] for k in extra},
        )
        return self.view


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


def _group(labels: IntArray, index: IntArray, pool: Detections) -> Sequences:
    """``Sequences.from_labels(labels, index, pool)``, without sorting all the members.

    The runs of ``labels`` are mostly sorted already (the previous output, sorted by id,
    then the new sequences), and each sequence's members are in time order, so a stable
    sort by label alone (timsort merges the runs) gives from_labels' order except within
    the few sequences that merged; only those are sorted by ``(t, frame_idx)`` again. Ties
    keep the order of ``index``, as from_labels' stable sort does.
    """
    t_all = pool.t[index]
    if len(index) == 0 or not np.isfinite(t_all).all():
        return Sequences.from_labels(labels, index, pool)
    order = np.argsort(labels, kind="stable")
    lab, idx, t = labels[order], index[order], t_all[order]
    fi = pool.frame_idx[idx]
    same = lab[1:] == lab[:-1]
    dt = t[1:] - t[:-1]
    bad = same & ((dt < 0) | ((dt == 0) & (fi[1:] < fi[:-1])))
    starts = np.flatnonzero(np.append(True, ~same))
    if bad.any():
        # Re-sort the members of the groups out of time order (they are contiguous).
        group = np.cumsum(np.append(True, ~same)) - 1
        redo = np.zeros(len(starts), bool)
        redo[group[1:][bad]] = True
        pos = np.flatnonzero(redo[group])
        sub = np.lexsort((fi[pos], t[pos], lab[pos]))
        idx = idx.copy()
        idx[pos] = idx[pos][sub]
    offsets = np.append(starts, len(lab)).astype(np.int64)
    return Sequences(lab[starts], offsets, idx, pool)


def _group_segments(
    prev: Sequences, new: Sequences, label: IntArray, base: int, pool: Detections
) -> Sequences:
    """What :func:`_group` gives for ``prev``'s and ``new``'s members labelled ``label``
    (one label per sequence: ``prev``'s rows, then ``new``'s), built from whole sequences.

    The sequences are ordered by label (stably, so a label's previous sequence comes first,
    then the new ones in row order), and the members are copied as slices of runs of
    sequences that stay next to each other, so the cost is a copy of the member arrays and
    a sort of the sequences, not a sort of every member. Members of a sequence are in time
    order (``prev`` is Merge's own output; ``new``'s order is checked), so a group is out
    of order only at a join of two sequences; only such groups are sorted again, as
    :func:`_group` does. Falls back to :func:`_group` for non-finite times.
    """
    n_prev = len(prev)
    lengths = np.concatenate([prev.length, new.length])
    new_mem = new.members + base
    t, fi = pool.t, pool.frame_idx
    new_ok = True
    if len(new_mem) > 1:
        tn, fn = t[new_mem], fi[new_mem]
        dt = tn[1:] - tn[:-1]
        inside = np.ones(len(new_mem) - 1, bool)
        inside[new.offsets[1:-1] - 1] = False  # joins of two new sequences
        new_ok = not bool((inside & ((dt < 0) | ((dt == 0) & (fn[1:] < fn[:-1])))).any())
    if not (new_ok and len(label) and bool(np.isfinite(pool.t).all())):
        labels = np.repeat(label, lengths)
        return _group(labels, np.concatenate([prev.members, new_mem]), pool)
    so = np.argsort(label, kind="stable")
    lab = label[so]
    # Runs of sequences that are consecutive in one source: one slice each.
    is_prev = so < n_prev
    cont = np.zeros(len(so), bool)
    cont[1:] = (so[1:] == so[:-1] + 1) & (is_prev[1:] == is_prev[:-1])
    heads = np.flatnonzero(~cont)
    tails = np.append(heads[1:], len(so)) - 1
    pieces = []
    for h, e, from_prev in zip(so[heads].tolist(), so[tails].tolist(), is_prev[heads].tolist(),
                               strict=True):  # fmt: skip
        if from_prev:
            pieces.append(prev.members[prev.offsets[h] : prev.offsets[e + 1]])
        else:
            a, b = h - n_prev, e - n_prev
            pieces.append(new_mem[new.offsets[a] : new.offsets[b + 1]])
    idx = np.concatenate(pieces) if pieces else np.zeros(0, np.int64)
    seg_len = lengths[so]
    seg_end = np.cumsum(seg_len)
    seg_start = seg_end - seg_len
    same = np.zeros(len(so), bool)
    same[1:] = lab[1:] == lab[:-1]
    starts_g = np.flatnonzero(~same)
    # Joins inside a group: last member of one sequence, first of the next.
    j = np.flatnonzero(same)
    a_pos, b_pos = idx[seg_end[j - 1] - 1], idx[seg_start[j]]
    dt = t[b_pos] - t[a_pos]
    bad_join = (dt < 0) | ((dt == 0) & (fi[b_pos] < fi[a_pos]))
    offsets = np.append(seg_start[starts_g], len(idx)).astype(np.int64)
    if bad_join.any():
        group = np.cumsum(~same) - 1
        redo_g = np.unique(group[j[bad_join]])
        g_len = np.diff(offsets)[redo_g]
        rank = np.arange(g_len.sum()) - np.repeat(np.cumsum(g_len) - g_len, g_len)
        pos = np.repeat(offsets[redo_g], g_len) + rank
        g_lab = np.repeat(redo_g, g_len)
        sub = np.lexsort((fi[idx[pos]], t[idx[pos]], g_lab))
        idx = idx.copy()
        idx[pos] = idx[pos][sub]
    return Sequences(lab[starts_g], offsets, idx, pool)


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
    #: Candidates per new sequence whose visibility is tested in one vectorised call.
    EAGER = 1

    def update(self, ctx: BatchContext, previous: Sequences | None, new: Sequences) -> Sequences:
        """Fold the new sequences, in start-time order, into the previous merged ones.

        The candidate pairs (overlap, time order, not visible in between) are found for
        all new sequences at once; a short loop over the new sequences then takes, for
        each, its best candidate that is still the end of a merged sequence, as the
        paper's iterative algorithm does one sequence at a time.
        """
        p = self.params
        prev = previous if previous is not None else Sequences.empty()
        if not hasattr(self, "_pool"):
            self._pool = _GrowingPool()
        pool = self._pool.extend(prev.detections, new.detections)
        base = len(prev.detections)
        n_prev, n_new = len(prev), len(new)
        # Segments: the previous outputs (by their last detection), then the new sequences.
        order = np.lexsort((new.id, new.start_t))
        rank = np.empty(n_new, np.int64)
        rank[order] = np.arange(n_new)
        seg_last = np.concatenate([prev.last, new.last + base])
        seg_rank = np.concatenate([np.full(n_prev, -1, np.int64), rank])
        first_new = new.first + base
        # Boxes of the detections the tests look at only (not the whole pool).
        ends = np.concatenate([first_new, seg_last])
        pos = np.unique(ends)
        boxes = np.column_stack(
            [pool.xmin_m[pos], pool.ymin_m[pos], pool.xmax_m[pos], pool.ymax_m[pos]]
        )
        q, c, iou = overlap_pairs_2d(
            boxes[np.searchsorted(pos, first_new)], boxes[np.searchsorted(pos, seg_last)]
        )
        d1, d2 = seg_last[c], first_new[q]
        ok = (iou >= p.min_iou) & (iou > 0) & (pool.t[d1] <= pool.t[d2])
        ok &= seg_rank[c] < rank[q]
        q, c, iou, d1, d2 = q[ok], c[ok], iou[ok], d1[ok], d2[ok]
        # Each query's candidates: latest d1 first, then the largest IoU.
        srt = np.lexsort((c, -iou, -pool.t[d1], rank[q]))
        q, c, d1, d2 = q[srt], c[srt], d1[srt], d2[srt]
        starts_a = np.searchsorted(rank[q], np.arange(n_new + 1), "left")
        # Visibility is the costly test: run it at once on each query's first candidates
        # (almost always the one taken) and one by one, on the cheap single-query path, on
        # the others that the loop reaches (testing them all at once costs far more: the
        # later candidates have long windows, and most are never reached).
        nth = np.arange(len(q)) - np.repeat(starts_a[:-1], np.diff(starts_a))
        vis = _Visibility(ctx.all_footprints())
        early = np.flatnonzero(nth < self.EAGER)
        hidden = np.zeros(len(q), np.int8)  # 0 unknown, 1 hidden, 2 seen
        d1_box = boxes[np.searchsorted(pos, d1)]
        seen = vis.seen_many(d1_box[early], pool.t[d1[early]] + p.guard_s,
                             pool.t[d2[early]] - p.guard_s)  # fmt: skip
        hidden[early] = np.where(seen, 2, 1)
        starts = starts_a.tolist()
        c_l, d1_l, d2_l, h_l = c.tolist(), d1.tolist(), d2.tolist(), hidden.tolist()
        t = pool.t
        is_tail = np.ones(len(seg_last), bool).tolist()
        seg_label = np.concatenate([prev.id, new.id]).tolist()
        for r in range(n_new):
            for k in range(starts[r], starts[r + 1]):
                s1 = c_l[k]
                if not is_tail[s1]:
                    continue
                if h_l[k] == 0:
                    a, b = d1_l[k], d2_l[k]
                    seen_k = vis.seen(d1_box[k], t[a] + p.guard_s, t[b] - p.guard_s)
                    h_l[k] = 2 if seen_k else 1
                if h_l[k] == 2 or not _similar(ctx, pool, d1_l[k], d2_l[k], p):
                    continue
                is_tail[s1] = False
                seg_label[n_prev + int(order[r])] = seg_label[s1]
                break
        label = np.asarray(seg_label, dtype=np.int64)
        return _group_segments(prev, new, label, base, pool)
