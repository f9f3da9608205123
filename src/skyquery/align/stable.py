"""Stable groups: keypoints of one world location over one stretch of video (paper §4.1).

A group holds the running mean of its members' SIFT descriptors, where its last keypoint
is in the current frame (carried from frame to frame by Lucas-Kanade optical flow), and the
normal equations of its world position (:mod:`skyquery.align.pose`). A keypoint joins a
group when its descriptor is within ``T_f`` of the group's mean AND the group's LK-tracked
last keypoint lands within ``T_d_px`` of it; otherwise it starts a new group. Groups that LK
loses, or that go unmatched for ``max_misses`` key frames, are closed and handed on to the
global groups. Only the active groups are held, so memory does not grow with the flight.

LK starts from the last frame's image motion (constant velocity), which keeps it on the
right place at low frame rates. Between key frames LK carries only a well-spread subset
of the groups (``track_max_groups``, the ones linked to global groups first): the frame
pose needs tens of them, not hundreds.
The other groups are *parked* at their key-frame position; at the next key frame
(:meth:`StableGroups.carry`) LK moves them from the key frame to the new one in one step,
starting from the image motion of the tracked groups, before the keypoints are matched.
Every group is therefore matched at every key frame exactly as if it had been tracked
frame by frame, and a parked group is observed at key frames only.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from skyquery.align.keypoints import Keypoints
from skyquery.align.params import AlignParams
from skyquery.align.pose import accumulate, solve_groups
from skyquery.arrays import BoolArray, FloatArray, Image, IndexArray

_LK_WIN = (13, 13)
_LK_LEVELS = 2
# When the last frame moved little (high frame rates), a smaller window on one pyramid
# level tracks as well at half the cost: started from the last motion, the residual is
# a change of velocity, and one level catches 9 px of it.
_LK_WIN_SMALL = (9, 9)
_LK_SMALL_LEVELS = 1
_LK_SMALL_MAX_SHIFT_PX = 6.0
_LK_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 0.03)


@dataclass(frozen=True)
class ClosedGroups:
    """Stable groups that were closed, placed in the world (parallel columns)."""

    xyz_m: FloatArray
    desc: npt.NDArray[np.float32]
    n_obs: npt.NDArray[np.int64]
    global_id: npt.NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.xyz_m)


class StableGroups:
    """The active stable groups of a stream of frames."""

    def __init__(self, params: AlignParams) -> None:
        self.params = params
        self.xy = np.zeros((0, 2), dtype=np.float32)
        self.desc_sum = np.zeros((0, 128), dtype=np.float32)
        self.n_desc = np.zeros(0, dtype=np.int64)
        self.ATA = np.zeros((0, 3, 3))
        self.ATb = np.zeros((0, 3))
        self.n_obs = np.zeros(0, dtype=np.int64)
        self.misses = np.zeros(0, dtype=np.int64)
        self.global_id = np.zeros(0, dtype=np.int64)
        #: Whether each group has a keypoint in the current frame.
        self.seen = np.zeros(0, dtype=bool)
        #: Each group's position at the odometry anchor (NaN for groups started after it).
        self.anchor_xy = np.zeros((0, 2), dtype=np.float32)
        #: Whether LK carries each group frame by frame (False: parked until the next key).
        self.tracked = np.zeros(0, dtype=bool)
        #: Groups LK lost since the last key frame (closed by the next :meth:`carry`).
        self.lost = np.zeros(0, dtype=bool)
        #: Each group's position in the last key frame (where a parked group waits).
        self.key_xy = np.zeros((0, 2), dtype=np.float32)
        self._key_img: Image | None = None
        #: Median LK displacement (px) of the groups kept by the last :meth:`track`.
        self.last_shift_px = 0.0
        self._shift_known = False
        self._flow_px = np.zeros(2, dtype=np.float32)

    def __len__(self) -> int:
        return len(self.xy)

    # ----- per frame -----------------------------------------------------------------
    @property
    def n_tracked(self) -> int:
        """Groups that LK carries frame by frame."""
        return int(self.tracked.sum())

    def track(self, prev: Image, cur: Image) -> None:
        """Move the tracked groups' last keypoints into ``cur`` with LK.

        Parked groups are not looked at (they are not seen in ``cur``). Groups that LK
        loses stop being tracked and are closed by the next :meth:`carry` (at the key
        frame), so that a frame between key frames does no bookkeeping of the arrays.
        """
        known = self._shift_known
        small = known and self.last_shift_px <= _LK_SMALL_MAX_SHIFT_PX
        self.last_shift_px = 0.0
        self._shift_known = False
        idx = np.flatnonzero(self.tracked)
        self.seen = np.zeros(len(self), dtype=bool)
        if len(idx) == 0:
            return
        guess = None
        if known:
            # Start from the last frame's image motion (constant velocity). At low frame
            # rates (2 fps: ~30 px per frame) LK started at zero motion is at the edge of
            # what two pyramid levels catch: on repetitive ground it locks onto the wrong
            # place, the groups lag behind the ground, and the poses built on them drift
            # by metres as the drone brakes into a turn.
            guess = self.xy[idx] + self._flow_px
        if small:
            p1, ok = _lk(prev, cur, self.xy[idx], guess, _LK_WIN_SMALL, _LK_SMALL_LEVELS)
        else:
            p1, ok = _lk(prev, cur, self.xy[idx], guess, _LK_WIN, _LK_LEVELS)
        if ok.any():
            d = p1[ok] - self.xy[idx[ok]]
            self.last_shift_px = float(np.median(np.hypot(*d.T)))
            self._flow_px = np.median(d, axis=0).astype(np.float32)
            self._shift_known = True
        self.xy[idx] = p1
        self.seen[idx] = ok
        self.tracked[idx[~ok]] = False
        self.lost[idx[~ok]] = True

    def carry(self, cur: Image) -> ClosedGroups:
        """Bring the parked groups from the last key frame into ``cur``; close the lost ones.

        The first guess is the similarity that maps the tracked groups' key-frame
        positions to their positions in ``cur`` (RANSAC); LK refines it from the key
        frame's image. The groups LK lost since the key frame are closed too. Call it on
        a key frame, before :meth:`match`.
        """
        park = np.flatnonzero(~self.tracked & ~self.lost)
        lost = self.lost.copy()
        if len(park) == 0:
            return self._close(lost)
        key = self._key_img
        if key is None or key.shape != cur.shape:
            lost[park] = True
            return self._close(lost)
        src = self.key_xy[park]
        guess = src
        tr = np.flatnonzero(self.tracked & self.seen)
        if len(tr) >= 6:
            M, _ = cv2.estimateAffinePartial2D(
                self.key_xy[tr].reshape(-1, 1, 2),
                self.xy[tr].reshape(-1, 1, 2),
                method=cv2.RANSAC,
                ransacReprojThreshold=2.0,
            )
            if M is not None:
                guess = (src @ M[:, :2].T + M[:, 2]).astype(np.float32)
        p1, ok = _lk(key, cur, src, guess, _LK_WIN, _LK_LEVELS)
        self.xy[park] = p1
        self.seen[park] = ok
        lost[park[~ok]] = True
        return self._close(lost)

    def new_key(self, cur: Image, max_tracked: int) -> None:
        """Make ``cur`` the key frame: remember it and choose the groups LK tracks.

        At most ``max_tracked`` groups are tracked, spread over an 8 x 5 grid of the
        image (round robin over the cells); within a cell, groups linked to a global
        group come first, then the most observed.
        """
        self._key_img = cur
        self.key_xy = self.xy.copy()
        n = len(self)
        if n <= max_tracked:
            self.tracked = np.ones(n, dtype=bool)
            return
        h, w = cur.shape[:2]
        gx = np.clip((self.xy[:, 0] * (8.0 / w)).astype(np.int64), 0, 7)
        gy = np.clip((self.xy[:, 1] * (5.0 / h)).astype(np.int64), 0, 4)
        cell = gy * 8 + gx
        score = (self.global_id >= 0) * 1_000_000 + self.n_obs
        order = np.lexsort((-score, cell))
        sc = cell[order]
        rank = np.arange(n) - np.searchsorted(sc, sc, side="left")
        pick = order[np.lexsort((-score[order], rank))[:max_tracked]]
        self.tracked = np.zeros(n, dtype=bool)
        self.tracked[pick] = True

    def match(self, kps: Keypoints) -> tuple[IndexArray, IndexArray, BoolArray]:
        """Match a key frame's keypoints to the groups (both of the paper's conditions).

        Returns ``(group_idx, kp_idx, unmatched_kp_mask)``: matched pairs are one-to-one.
        Matched groups move to their keypoint and take its descriptor into their mean;
        groups left unmatched count a miss.
        """
        p = self.params
        n_kp = len(kps)
        if len(self) == 0 or n_kp == 0:
            self.misses += 1
            return np.zeros(0, np.intp), np.zeros(0, np.intp), np.ones(n_kp, dtype=bool)
        tree = cKDTree(kps.xy_px)
        k = min(4, n_kp)
        dist, idx = tree.query(self.xy, k=k, distance_upper_bound=p.T_d_px)
        dist = dist.reshape(len(self), k)
        idx = idx.reshape(len(self), k)
        valid = np.isfinite(dist)
        g_rows = np.repeat(np.arange(len(self)), k)[valid.ravel()]
        kp_cols = idx.ravel()[valid.ravel()]
        mean = self.desc_sum[g_rows] / self.n_desc[g_rows, None]
        dd = np.linalg.norm(mean - kps.desc[kp_cols], axis=1)
        good = dd < p.T_f
        g_rows, kp_cols, dd = g_rows[good], kp_cols[good], dd[good]
        # One-to-one: best descriptor distance first, each group and keypoint used once.
        order = np.argsort(dd, kind="stable")
        g_rows, kp_cols = g_rows[order], kp_cols[order]
        _, first_g = np.unique(g_rows, return_index=True)
        g_rows, kp_cols = g_rows[first_g], kp_cols[first_g]
        _, first_k = np.unique(kp_cols, return_index=True)
        g_rows, kp_cols = g_rows[first_k], kp_cols[first_k]
        self.xy[g_rows] = kps.xy_px[kp_cols].astype(np.float32)
        self.desc_sum[g_rows] += kps.desc[kp_cols]
        self.n_desc[g_rows] += 1
        matched = np.zeros(len(self), dtype=bool)
        matched[g_rows] = True
        self.misses[matched] = 0
        self.misses[~matched] += 1
        self.seen |= matched
        unmatched = np.ones(n_kp, dtype=bool)
        unmatched[kp_cols] = False
        return g_rows.astype(np.intp), kp_cols.astype(np.intp), unmatched

    def add(self, kps: Keypoints, mask: BoolArray) -> IndexArray:
        """Start a group for each masked keypoint; returns the new groups' indices."""
        n_new = int(mask.sum())
        start = len(self)
        self.xy = np.vstack([self.xy, kps.xy_px[mask].astype(np.float32)])
        self.desc_sum = np.vstack([self.desc_sum, kps.desc[mask]])
        self.n_desc = np.concatenate([self.n_desc, np.ones(n_new, dtype=np.int64)])
        self.ATA = np.concatenate([self.ATA, np.zeros((n_new, 3, 3))])
        self.ATb = np.concatenate([self.ATb, np.zeros((n_new, 3))])
        self.n_obs = np.concatenate([self.n_obs, np.zeros(n_new, dtype=np.int64)])
        self.misses = np.concatenate([self.misses, np.zeros(n_new, dtype=np.int64)])
        self.global_id = np.concatenate([self.global_id, np.full(n_new, -1, dtype=np.int64)])
        self.seen = np.concatenate([self.seen, np.ones(n_new, dtype=bool)])
        self.anchor_xy = np.vstack([self.anchor_xy, np.full((n_new, 2), np.nan, np.float32)])
        self.tracked = np.concatenate([self.tracked, np.ones(n_new, dtype=bool)])
        self.lost = np.concatenate([self.lost, np.zeros(n_new, dtype=bool)])
        self.key_xy = np.vstack([self.key_xy, kps.xy_px[mask].astype(np.float32)])
        return np.arange(start, start + n_new, dtype=np.intp)

    def observe(
        self,
        idx: IndexArray,
        xn: FloatArray,
        yn: FloatArray,
        pose: tuple[float, ...],
        weight: float = 1.0,
    ) -> None:
        """Add one frame's observations (normalised pixels) under its pose.

        The pose is the frame's GPS/compass pose, or an absolute one (a reference match)
        that counts ``weight`` times as much.
        """
        if len(idx) == 0:
            return
        x, y, h, yaw = pose
        accumulate(self.ATA, self.ATb, idx, xn, yn, x, y, h, yaw, unique=True, weight=weight)
        self.n_obs[idx] += 1

    def positions(self, idx: IndexArray) -> FloatArray:
        """Current least-squares world positions (M, 3) of some groups."""
        if len(idx) == 0:
            return np.zeros((0, 3))
        return solve_groups(self.ATA[idx], self.ATb[idx], self.params.height_prior_weight)

    def mean_desc(self, idx: IndexArray) -> npt.NDArray[np.float32]:
        """Mean descriptors of some groups."""
        out = self.desc_sum[idx] / self.n_desc[idx, None]
        return np.asarray(out, dtype=np.float32)

    def set_anchor(self) -> None:
        """Remember every group's current position as the odometry anchor."""
        self.anchor_xy = self.xy.copy()

    def close_stale(self) -> ClosedGroups:
        """Close the groups unmatched for more than ``max_misses`` key frames."""
        return self._close(self.misses > self.params.max_misses)

    def close_all(self) -> ClosedGroups:
        """Close every group (end of stream, or dropped frames)."""
        self._key_img = None
        self._shift_known = False
        return self._close(np.ones(len(self), dtype=bool))

    def _close(self, mask: BoolArray) -> ClosedGroups:
        placed = mask & (self.n_obs >= self.params.min_group_obs)
        idx = np.flatnonzero(placed)
        out = ClosedGroups(
            self.positions(idx),
            self.mean_desc(idx),
            self.n_obs[idx].copy(),
            self.global_id[idx].copy(),
        )
        if mask.any():
            keep = ~mask
            self.xy = self.xy[keep]
            self.desc_sum = self.desc_sum[keep]
            self.n_desc = self.n_desc[keep]
            self.ATA = self.ATA[keep]
            self.ATb = self.ATb[keep]
            self.n_obs = self.n_obs[keep]
            self.misses = self.misses[keep]
            self.global_id = self.global_id[keep]
            self.seen = self.seen[keep]
            self.anchor_xy = self.anchor_xy[keep]
            self.tracked = self.tracked[keep]
            self.lost = self.lost[keep]
            self.key_xy = self.key_xy[keep]
        return out


def _lk(
    prev: Image,
    cur: Image,
    xy: npt.NDArray[np.float32],
    guess: npt.NDArray[np.float32] | None,
    win: tuple[int, int],
    levels: int,
) -> tuple[npt.NDArray[np.float32], BoolArray]:
    """LK of points (continuous pixels) from ``prev`` into ``cur``: new positions, kept mask.

    A point is kept when LK converged and it landed inside ``cur`` (1 px from the border).
    """
    p0 = (xy - 0.5).reshape(-1, 1, 2).astype(np.float32)
    if guess is None:
        p1, st, _ = cv2.calcOpticalFlowPyrLK(
            prev, cur, p0, None, winSize=win, maxLevel=levels, criteria=_LK_CRITERIA
        )
    else:
        p1, st, _ = cv2.calcOpticalFlowPyrLK(
            prev,
            cur,
            p0,
            (guess - 0.5).reshape(-1, 1, 2).astype(np.float32),
            winSize=win,
            maxLevel=levels,
            criteria=_LK_CRITERIA,
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
        )
    out = (p1.reshape(-1, 2) + 0.5).astype(np.float32)
    h, w = cur.shape[:2]
    ok = st.ravel().astype(bool)
    ok &= (out[:, 0] > 1) & (out[:, 0] < w - 1) & (out[:, 1] > 1) & (out[:, 1] < h - 1)
    return out, ok
