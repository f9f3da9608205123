"""SORT over many flights at once: one tracker step advances every flight by one frame.

:func:`~skyquery.engine.track.sort.track` runs one sequence; its per-frame cost is mostly fixed
NumPy overhead, and its dense IoU matrix grows with the square of the boxes in a frame.
The engine tracks every flight of a batch, so this module steps all of them together and
finds the overlapping (detection, track) pairs sparsely, flight by flight, from a sort on
``(flight, x)``. The result is the published algorithm run on each flight on its own:

* each flight's frame ``first + k`` is step ``k`` (so "the first ``min_hits`` frames"
  counts per flight, and empty frames are steps, as in :func:`track`);
* a flight's detections only ever meet its own tracks;
* a flight whose matching is unambiguous (each detection and each track has at most one
  IoU above the threshold, and there is at least one) takes those pairs, exactly as
  :func:`~skyquery.engine.track.associate` does; any other flight is handed, alone, to
  ``associate`` on its dense IoU matrix, which then runs the Hungarian method;
* tracks keep their creation order within each flight, and new tracks are created in the
  published order, so the Kalman states are the same numbers.

The Kalman filter is :mod:`skyquery.engine.track.kalman`, row by row the same arithmetic.
A test checks that the reported (track, detection) pairs equal :func:`track` per flight.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from skyquery.arrays import FloatArray, IntArray
from skyquery.engine.track import kalman
from skyquery.engine.track.sort import TrackParams, associate, iou_matrix


def overlap_pairs(
    a_xyxy: FloatArray,
    a_code: IntArray,
    b_xyxy: FloatArray,
    b_code: IntArray,
    code_stride: float | None = None,
) -> tuple[IntArray, IntArray, FloatArray]:
    """Every ``(i, j)`` with the same code whose boxes overlap, and their IoU.

    Boxes of ``b`` are sorted on ``code * code_stride + xmin``; each box of ``a`` looks at
    the ``b`` boxes of its code whose ``xmin`` lies within the widest ``b`` box to its left,
    so no overlapping pair is missed and no dense matrix is built. ``code_stride`` must
    exceed the x extent of all boxes by a margin (default: four times it).
    """
    e = np.zeros(0, np.int64)
    if len(a_xyxy) == 0 or len(b_xyxy) == 0:
        return e, e.copy(), np.zeros(0)
    if code_stride is None:
        lo = min(float(a_xyxy[:, 0].min()), float(b_xyxy[:, 0].min()))
        hi = max(float(a_xyxy[:, 2].max()), float(b_xyxy[:, 2].max()))
        code_stride = 4.0 * max(hi - lo, 1.0) + abs(lo) + abs(hi)
    bkey = b_code * code_stride + b_xyxy[:, 0]
    order = np.argsort(bkey, kind="stable")
    skey = bkey[order]
    wmax = float(np.max(b_xyxy[:, 2] - b_xyxy[:, 0]))
    abase = a_code * code_stride
    lo_i = np.searchsorted(skey, abase + (a_xyxy[:, 0] - wmax), "left")
    hi_i = np.searchsorted(skey, abase + a_xyxy[:, 2], "left")
    cnt = np.maximum(hi_i - lo_i, 0)
    total = int(cnt.sum())
    if total == 0:
        return e, e.copy(), np.zeros(0)
    ii = np.repeat(np.arange(len(a_xyxy), dtype=np.int64), cnt)
    jj = order[np.arange(total) + np.repeat(lo_i - (np.cumsum(cnt) - cnt), cnt)]
    return _pair_iou(a_xyxy, b_xyxy, ii, jj, a_code[ii] == b_code[jj])


def _overlap_pairs_one(
    a_xyxy: FloatArray, b_xyxy: FloatArray
) -> tuple[IntArray, IntArray, FloatArray]:
    """:func:`overlap_pairs` when every box has the same code: the same pairs, in the same
    order, with the same IoU (a key ``0 * stride + x`` is ``x``), without the code keys."""
    e = np.zeros(0, np.int64)
    if len(a_xyxy) == 0 or len(b_xyxy) == 0:
        return e, e.copy(), np.zeros(0)
    order = np.argsort(b_xyxy[:, 0], kind="stable")
    skey = b_xyxy[order, 0]
    wmax = float(np.max(b_xyxy[:, 2] - b_xyxy[:, 0]))
    lo_i = np.searchsorted(skey, a_xyxy[:, 0] - wmax, "left")
    cnt = np.searchsorted(skey, a_xyxy[:, 2], "left")
    cnt -= lo_i
    np.maximum(cnt, 0, out=cnt)
    total = int(cnt.sum())
    if total == 0:
        return e, e.copy(), np.zeros(0)
    ii = np.repeat(np.arange(len(a_xyxy), dtype=np.int64), cnt)
    jj = order[np.arange(total) + np.repeat(lo_i - (np.cumsum(cnt) - cnt), cnt)]
    return _pair_iou(a_xyxy, b_xyxy, ii, jj)


def _pair_iou(
    a_xyxy: FloatArray,
    b_xyxy: FloatArray,
    ii: IntArray,
    jj: IntArray,
    same: npt.NDArray[np.bool_] | None = None,
) -> tuple[IntArray, IntArray, FloatArray]:
    """The candidate pairs ``(ii, jj)`` whose boxes overlap (and, given ``same``, share a
    code), with their IoU, in the candidates' order."""
    a, b = a_xyxy[ii], b_xyxy[jj]
    w = np.minimum(a[:, 2], b[:, 2])
    w -= np.maximum(a[:, 0], b[:, 0])
    h = np.minimum(a[:, 3], b[:, 3])
    h -= np.maximum(a[:, 1], b[:, 1])
    ok = w > 0
    ok &= h > 0
    if same is not None:
        ok &= same
    ii, jj, a, b = ii[ok], jj[ok], a[ok], b[ok]
    inter = w[ok]
    inter *= h[ok]
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    area_a += area_b
    area_a -= inter
    return ii, jj, np.divide(inter, area_a, out=area_a)


def overlap_pairs_2d(
    a_xyxy: FloatArray, b_xyxy: FloatArray
) -> tuple[IntArray, IntArray, FloatArray]:
    """Every overlapping ``(i, j)`` and its IoU, hashing ``b`` into horizontal bands too.

    A ``b`` box belongs to the band of its ``ymin`` (bands twice the tallest box); an ``a``
    box is asked in each band that can hold an overlapping box (two or three), so that a
    query meets only its neighbours, not a whole column of the map.
    """
    e = np.zeros(0, np.int64)
    if len(a_xyxy) == 0 or len(b_xyxy) == 0:
        return e, e.copy(), np.zeros(0)
    hmax = float(np.max(b_xyxy[:, 3] - b_xyxy[:, 1]))
    band = max(2.0 * max(hmax, float(np.max(a_xyxy[:, 3] - a_xyxy[:, 1]))), 1e-6)
    y0 = min(float(a_xyxy[:, 1].min()), float(b_xyxy[:, 1].min())) - hmax
    b_code = np.floor((b_xyxy[:, 1] - y0) / band).astype(np.int64)
    lo = np.floor((a_xyxy[:, 1] - hmax - y0) / band).astype(np.int64)
    hi = np.floor((a_xyxy[:, 3] - y0) / band).astype(np.int64)
    cnt = np.maximum(hi - lo + 1, 0)
    qi = np.repeat(np.arange(len(a_xyxy), dtype=np.int64), cnt)
    q_code = np.repeat(lo, cnt) + (np.arange(len(qi)) - np.repeat(np.cumsum(cnt) - cnt, cnt))
    i, j, iou = overlap_pairs(a_xyxy[qi], q_code, b_xyxy, b_code)
    return qi[i], j, iou


def sort_flights(
    code: IntArray, frame: IntArray, xyxy: FloatArray, params: TrackParams
) -> tuple[IntArray, IntArray]:
    """SORT on every flight at once; returns the reported ``(detection row, track id)``.

    Parameters
    ----------
    code : (n,) int
        The flight of each detection, as a small integer.
    frame : (n,) int
        Frame index within the flight; each flight is stepped from its first to its last
        frame with detections.
    xyxy : (n, 4) float
        World boxes.
    params : TrackParams

    Returns
    -------
    det, track_id : ndarray of int
        One row per reported box: the detection that updated the track, and the track's id
        (unique across flights). Rows come step by step.
    """
    n = len(frame)
    e = np.zeros(0, np.int64)
    if n == 0:
        return e, e.copy()
    code = np.asarray(code, np.int64)
    frame = np.asarray(frame, np.int64)
    n_codes = int(code.max()) + 1
    first = np.full(n_codes, np.iinfo(np.int64).max)
    np.minimum.at(first, code, frame)
    step = frame - first[code]
    order = np.lexsort((np.arange(n), code, step))
    n_steps = int(step.max()) + 1
    bounds = np.searchsorted(step[order], np.arange(n_steps + 1), "left").tolist()
    boxes = np.asarray(xyxy, np.float64)[order]
    dcode_all = code[order]
    z_all = kalman.xyxy_to_z(boxes).T.copy()
    thr = float(params.iou_threshold)
    lo_x, hi_x = float(boxes[:, 0].min()), float(boxes[:, 2].max())
    # Predicted boxes stay near the detections; a far-off one overlaps nothing anyway.
    stride = 4.0 * max(hi_x - lo_x, 1.0) + abs(lo_x) + abs(hi_x)

    # The Kalman states as block columns (x and the non-zero covariance blocks).
    st = np.empty((kalman.BLOCK_ROWS, 0))
    ids = e.copy()
    tcode = e.copy()
    streak = e.copy()
    tsu = e.copy()
    next_id = 1
    out_det: list[IntArray] = []
    out_id: list[IntArray] = []
    for k in range(n_steps):
        a, b = bounds[k], bounds[k + 1]
        m = b - a
        dc = dcode_all[a:b]
        if st.shape[1]:
            kalman.block_predict(st)
            streak[tsu > 0] = 0
            tsu += 1
            pred = kalman.x_to_xyxy(st[:4].T)
            if np.isnan(pred).any():
                keep = ~np.isnan(pred).any(1)
                st, pred = st[:, keep], pred[keep]
                ids, tcode, streak, tsu = ids[keep], tcode[keep], streak[keep], tsu[keep]
            track_det = np.full(st.shape[1], -1, np.int64)
            if m:
                # Sparse pairs even for one flight: a frame of 100+ boxes meets only its
                # neighbours, and the dense IoU matrix is built only when it is ambiguous.
                mdet, mtrk, new_local = _associate_step(
                    boxes[a:b], dc, pred, tcode, thr, n_codes, stride
                )
                if len(mtrk):
                    upd = st[:, mtrk]
                    kalman.block_update(upd, z_all[:, a + mdet])
                    st[:, mtrk] = upd
                    streak[mtrk] += 1
                    tsu[mtrk] = 0
                    track_det[mtrk] = mdet + a
            else:
                new_local = e
        else:
            track_det = e
            new_local = np.arange(m, dtype=np.int64)
        if len(new_local):
            kn = len(new_local)
            new_st = kalman.block_initiate(z_all[:, a + new_local].T)
            st = np.concatenate([st, new_st], axis=1)
            ids = np.concatenate([ids, np.arange(next_id, next_id + kn)])
            next_id += kn
            tcode = np.concatenate([tcode, dc[new_local]])
            zeros = np.zeros(kn, np.int64)
            streak = np.concatenate([streak, zeros])
            tsu = np.concatenate([tsu, zeros])
            track_det = np.concatenate([track_det, new_local + a])
        shown = tsu < 1
        if k + 1 > params.min_hits:
            shown &= streak >= params.min_hits
        if shown.any():
            out_det.append(track_det[shown])
            out_id.append(ids[shown])
        dead = tsu > params.max_age
        if dead.any():
            keep = ~dead
            st = st[:, keep]
            ids, tcode, streak, tsu = ids[keep], tcode[keep], streak[keep], tsu[keep]
    if not out_det:
        return e, e.copy()
    return order[np.concatenate(out_det)], np.concatenate(out_id)


def _associate_step(
    dets: FloatArray, dcode: IntArray, pred: FloatArray, tcode: IntArray, thr: float,
    n_codes: int, stride: float,
) -> tuple[IntArray, IntArray, IntArray]:  # fmt: skip
    """One step's matching, flight by flight (see the module docstring)."""
    m = len(dets)
    if n_codes == 1:
        di, tj, iou = _overlap_pairs_one(dets, pred)
    else:
        di, tj, iou = overlap_pairs(dets, dcode, pred, tcode, stride)
    above = iou > thr
    di, tj = di[above], tj[above]
    if n_codes == 1:
        if len(di):
            # di is ascending, so a detection with two pairs shows as a repeat.
            clear = not (di[1:] == di[:-1]).any() and int(np.bincount(tj).max()) == 1
        else:
            clear = len(pred) == 0
    else:
        clear = False
    if clear:
        # One flight, unambiguous: the same pairs as the general test below finds.
        matched = np.zeros(m, bool)
        matched[di] = True
        return di, tj, np.flatnonzero(~matched)
    n_det = np.bincount(dcode, minlength=n_codes)
    n_trk = np.bincount(tcode, minlength=n_codes)
    per_det = np.bincount(di, minlength=m)
    per_trk = np.bincount(tj, minlength=len(pred))
    pairs = np.bincount(dcode[di], minlength=n_codes)
    bad = np.bincount(dcode, weights=per_det > 1, minlength=n_codes) > 0
    bad |= np.bincount(tcode, weights=per_trk > 1, minlength=n_codes) > 0
    # associate() takes the direct pairs only when some pair is above the threshold.
    bad |= (n_det > 0) & (n_trk > 0) & (pairs == 0)
    if not bad.any():
        matched = np.zeros(m, bool)
        matched[di] = True
        return di, tj, np.flatnonzero(~matched)
    keep = ~bad[dcode[di]]
    mdet, mtrk = [di[keep]], [tj[keep]]
    matched = np.zeros(m, bool)
    matched[di[keep]] = True
    new = [np.flatnonzero(~matched & ~bad[dcode])]
    new_code = [dcode[new[0]]]
    for c in np.flatnonzero(bad).tolist():
        rows = np.flatnonzero(dcode == c)
        cols = np.flatnonzero(tcode == c)
        r, cc, nd = associate(iou_matrix(dets[rows], pred[cols]), thr)
        mdet.append(rows[r])
        mtrk.append(cols[cc])
        new.append(rows[nd])
        new_code.append(np.full(len(nd), c, np.int64))
    md, mt = np.concatenate(mdet), np.concatenate(mtrk)
    srt = np.argsort(md, kind="stable")
    nw, nc = np.concatenate(new), np.concatenate(new_code)
    # New tracks flight by flight, each flight's in the published order.
    return md[srt], mt[srt], nw[np.argsort(nc, kind="stable")]
