"""SORT (Bewley et al. 2016), vectorised across tracks.

The algorithm is the published one, step for step, so that its output is the same:

1. every track is predicted one frame ahead (:func:`~skyquery.engine.track.kalman.predict`,
   with the area clamp); a track whose predicted box is not finite is dropped;
2. detections and predicted boxes are matched on IoU: when each detection and each track
   has at most one IoU above the threshold those pairs are taken directly, otherwise the
   Hungarian method maximises total IoU; matched pairs with IoU below the threshold are
   undone;
3. matched tracks are updated with their detection; each unmatched detection starts a
   track, in the published order (unmatched detections first, then those of undone pairs);
4. a track is reported when it was updated in this frame and either its hit streak reaches
   ``min_hits`` or the frame is one of the first ``min_hits``; the reported box is the
   updated state, not the detection;
5. a track that has gone more than ``max_age`` frames without an update is removed.

Track ids count from 1 in each :class:`SortTracker` (the published code keeps one global
counter and writes ``id + 1``; ids here equal that up to relabelling). Tracks are kept in
creation order, so ids ascend along the arrays; frames are reported in descending id
order, the order in which the published code writes them.

Boxes are ``x1, y1, x2, y2`` in any unit: pixels for MOTChallenge files, metres for the
engine's world boxes. The filter constants are SORT's, unitless.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from skyquery.arrays import FloatArray, IntArray
from skyquery.engine.track import kalman
from skyquery.errors import ParamError


@dataclass(frozen=True)
class TrackParams:
    """Parameters of SORT, with the published defaults.

    Parameters
    ----------
    max_age : int
        A track is removed once it has gone more than this many frames without a match.
    min_hits : int
        A track is reported only after this many consecutive matches (except in the first
        ``min_hits`` frames of a sequence).
    iou_threshold : float
        The least IoU, in ``[0, 1]``, of a detection and a predicted box that may match.
    """

    max_age: int = 1
    min_hits: int = 3
    iou_threshold: float = 0.3

    def __post_init__(self) -> None:
        for name in ("max_age", "min_hits"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
                raise ParamError(f"{name} must be an integer >= 0, got {v!r}")
        t = self.iou_threshold
        if isinstance(t, bool) or not isinstance(t, int | float) or not 0.0 <= t <= 1.0:
            raise ParamError(f"iou_threshold must be a number in [0, 1], got {t!r}")


def iou_matrix(a_xyxy: FloatArray, b_xyxy: FloatArray) -> FloatArray:
    """IoU of every box of ``a`` ``(m, 4)`` with every box of ``b`` ``(n, 4)``: ``(m, n)``."""
    a = a_xyxy[:, None, :]
    b = b_xyxy[None, :, :]
    w = np.maximum(0.0, np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]))
    h = np.maximum(0.0, np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]))
    inter = w * h
    area_a = (a[..., 2] - a[..., 0]) * (a[..., 3] - a[..., 1])
    area_b = (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])
    out: FloatArray = inter / (area_a + area_b - inter)
    return out


def associate(iou: FloatArray, threshold: float) -> tuple[IntArray, IntArray, IntArray]:
    """Match detections (rows of ``iou``) to tracks (columns) as the published SORT does.

    Returns
    -------
    det, trk : ndarray of int
        The matched pairs, sorted by detection.
    new_det : ndarray of int
        The unmatched detections in the published order: those never assigned, ascending,
        then those whose assignment had an IoU below ``threshold``, ascending.
    """
    m, n = iou.shape
    if m == 0 or n == 0:
        empty = np.empty(0, np.int64)
        return empty, empty, np.arange(m, dtype=np.int64)
    above = iou > threshold
    if above.sum(1).max() == 1 and above.sum(0).max() == 1:
        rows, cols = np.nonzero(above)
    else:
        rows, cols = linear_sum_assignment(-iou)
    rows = rows.astype(np.int64)
    cols = cols.astype(np.int64)
    good = iou[rows, cols] >= threshold
    assigned = np.zeros(m, bool)
    assigned[rows] = True
    new_det = np.concatenate([np.flatnonzero(~assigned), rows[~good]])
    return rows[good], cols[good], new_det


@dataclass(frozen=True)
class FrameTracks:
    """What one frame of SORT reports, in descending id order.

    Attributes
    ----------
    ids : ndarray of int, (k,)
        Track ids (from 1).
    xyxy : ndarray of float, (k, 4)
        The tracks' updated boxes ``x1, y1, x2, y2``.
    det : ndarray of int, (k,)
        The index, into this frame's detections, of the detection that updated each track.
    det_track_id : ndarray of int, (m,)
        For every detection of the frame, the id of the track it matched or started
        (reported or not).
    """

    ids: IntArray
    xyxy: FloatArray
    det: IntArray
    det_track_id: IntArray


@dataclass
class SortTracker:
    """A running SORT tracker: feed it one frame of detections at a time with :meth:`step`.

    Examples
    --------
    >>> import numpy as np
    >>> trk = SortTracker(TrackParams(min_hits=1))
    >>> trk.step(np.array([[0.0, 0.0, 10.0, 20.0]])).ids
    array([1])
    """

    params: TrackParams = field(default_factory=TrackParams)
    frame_count: int = 0
    next_id: int = 1
    x: FloatArray = field(default_factory=lambda: np.empty((0, 7)))
    P: FloatArray = field(default_factory=lambda: np.empty((0, 7, 7)))
    ids: IntArray = field(default_factory=lambda: np.empty(0, np.int64))
    hit_streak: IntArray = field(default_factory=lambda: np.empty(0, np.int64))
    time_since_update: IntArray = field(default_factory=lambda: np.empty(0, np.int64))

    def step(self, dets_xyxy: FloatArray) -> FrameTracks:
        """Advance one frame with this frame's detections ``(m, 4)`` (``x1, y1, x2, y2``)."""
        p = self.params
        self.frame_count += 1
        dets = np.asarray(dets_xyxy, dtype=np.float64).reshape(-1, 4)
        m = len(dets)
        x, P = self.x, self.P
        ids, streak, tsu = self.ids, self.hit_streak, self.time_since_update
        if len(x):
            # predict() returns fresh arrays, so everything below may write in place.
            x, P = kalman.predict(x, P)
            streak = np.where(tsu > 0, 0, streak)
            tsu = tsu + 1
            pred = kalman.x_to_xyxy(x)
            nan = np.isnan(pred).any(1)
            if nan.any():
                keep = ~nan
                x, P, pred = x[keep], P[keep], pred[keep]
                ids, streak, tsu = ids[keep], streak[keep], tsu[keep]
            mdet, mtrk, new_det = associate(iou_matrix(dets, pred), p.iou_threshold)
            track_det = np.full(len(x), -1, np.int64)
            if len(mtrk):
                x[mtrk], P[mtrk] = kalman.update(x[mtrk], P[mtrk], kalman.xyxy_to_z(dets[mdet]))
                streak[mtrk] += 1
                tsu[mtrk] = 0
                track_det[mtrk] = mdet
        else:
            new_det = np.arange(m, dtype=np.int64)
            track_det = np.empty(0, np.int64)
        if len(new_det):
            k = len(new_det)
            xn, Pn = kalman.initiate(kalman.xyxy_to_z(dets[new_det]))
            x = np.concatenate([x, xn])
            P = np.concatenate([P, Pn])
            ids = np.concatenate([ids, np.arange(self.next_id, self.next_id + k)])
            self.next_id += k
            zeros = np.zeros(k, np.int64)
            streak = np.concatenate([streak, zeros])
            tsu = np.concatenate([tsu, zeros])
            track_det = np.concatenate([track_det, new_det])

        shown = tsu < 1
        if self.frame_count > p.min_hits:
            shown &= streak >= p.min_hits
        sel = np.flatnonzero(shown)[::-1]
        det_track_id = np.empty(m, np.int64)
        hit = track_det >= 0
        det_track_id[track_det[hit]] = ids[hit]
        out = FrameTracks(
            ids=ids[sel],
            xyxy=kalman.x_to_xyxy(x[sel]),
            det=track_det[sel],
            det_track_id=det_track_id,
        )
        dead = tsu > p.max_age
        if dead.any():
            keep = ~dead
            x, P = x[keep], P[keep]
            ids, streak, tsu = ids[keep], streak[keep], tsu[keep]
        self.x, self.P, self.ids = x, P, ids
        self.hit_streak, self.time_since_update = streak, tsu
        return out


@dataclass(frozen=True)
class Tracks:
    """SORT's output over a whole sequence, as parallel columns (one row per reported box).

    Attributes
    ----------
    frame : ndarray of int, (k,)
        Frame number of each row; rows are in frame order, then descending id.
    ids : ndarray of int, (k,)
        Track id, from 1.
    xyxy : ndarray of float, (k, 4)
        The track's filtered box in that frame.
    det : ndarray of int, (k,)
        Row index, into the input detections, of the detection that updated the track.
    det_track_id : ndarray of int, (n,)
        For every input detection, the id of the track it matched or started.
    """

    frame: IntArray
    ids: IntArray
    xyxy: FloatArray
    det: IntArray
    det_track_id: IntArray

    def __len__(self) -> int:
        return len(self.frame)


def track(
    frame: IntArray,
    xyxy: FloatArray,
    params: TrackParams | None = None,
    *,
    first_frame: int = 1,
    last_frame: int | None = None,
) -> Tracks:
    """Run SORT over a sequence of detections given as columns.

    Every frame from ``first_frame`` to ``last_frame`` (default: the largest frame number)
    is a tracker step, including frames without detections, as in the published code.

    Parameters
    ----------
    frame : ndarray of int, (n,)
        Frame number of each detection.
    xyxy : ndarray of float, (n, 4)
        Boxes ``x1, y1, x2, y2`` (pixels, or metres for world boxes).
    params : TrackParams, optional
        SORT's parameters; the published defaults when omitted.
    first_frame, last_frame : int
        The frame range to step through.

    Returns
    -------
    Tracks
        The reported boxes, and the track of every detection.

    Examples
    --------
    >>> import numpy as np
    >>> boxes = np.array([[0.0, 0.0, 10.0, 10.0], [1.0, 0.0, 11.0, 10.0]])
    >>> track(np.array([1, 2]), boxes, TrackParams(min_hits=1)).ids
    array([1, 1])
    """
    frame = np.asarray(frame, dtype=np.int64).reshape(-1)
    xyxy = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    if len(frame) != len(xyxy):
        raise ParamError(
            f"expected one box per frame number, got {len(xyxy)} boxes and {len(frame)} frames"
        )
    tracker = SortTracker(params or TrackParams())
    n = len(frame)
    if last_frame is None:
        last_frame = int(frame.max()) if n else first_frame - 1
    order = np.argsort(frame, kind="stable")
    fs = frame[order]
    frames = np.arange(first_frame, last_frame + 1)
    lo = np.searchsorted(fs, frames, "left")
    hi = np.searchsorted(fs, frames, "right")
    parts_f, parts_i, parts_b, parts_d = [], [], [], []
    det_track_id = np.full(n, -1, np.int64)
    for f, a, b in zip(frames.tolist(), lo.tolist(), hi.tolist(), strict=True):
        rows = order[a:b]
        out = tracker.step(xyxy[rows])
        det_track_id[rows] = out.det_track_id
        if len(out.ids):
            parts_f.append(np.full(len(out.ids), f, np.int64))
            parts_i.append(out.ids)
            parts_b.append(out.xyxy)
            parts_d.append(rows[out.det])
    if not parts_f:
        e = np.empty(0, np.int64)
        return Tracks(e, e.copy(), np.empty((0, 4)), e.copy(), det_track_id)
    return Tracks(
        frame=np.concatenate(parts_f),
        ids=np.concatenate(parts_i),
        xyxy=np.concatenate(parts_b),
        det=np.concatenate(parts_d),
        det_track_id=det_track_id,
    )
