"""Stable groups: keypoints of one world location over one stretch of video (paper §4.1).

A group holds the running mean of its members' SIFT descriptors, where its last keypoint
is in the current frame (carried from frame to frame by Lucas-Kanade optical flow), and the
normal equations of its world position (:mod:`skyquery.align.pose`). A keypoint joins a
group when its descriptor is within ``T_f`` of the group's mean AND the group's LK-tracked
last keypoint lands within ``T_d_px`` of it; otherwise it starts a new group. Groups that LK
loses, or that go unmatched for ``max_misses`` key frames, are closed and handed on to the
global groups. Only the active groups are held, so memory does not grow with the flight.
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

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.intp]
Image = npt.NDArray[np.uint8]

_LK_WIN = (13, 13)
_LK_LEVELS = 2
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
        #: Median LK displacement (px) of the groups kept by the last :meth:`track`.
        self.last_shift_px = 0.0

    def __len__(self) -> int:
        return len(self.xy)

    # ----- per frame -----------------------------------------------------------------
    def track(self, prev: Image, cur: Image) -> ClosedGroups:
        """Move every group's last keypoint into ``cur`` with LK; close the lost groups."""
        self.last_shift_px = 0.0
        if len(self) == 0:
            self.seen = np.zeros(0, dtype=bool)
            return self._close(np.zeros(0, dtype=bool))
        p1, st, _ = cv2.calcOpticalFlowPyrLK(
            prev,
            cur,
            (self.xy - 0.5).reshape(-1, 1, 2),
            None,
            winSize=_LK_WIN,
            maxLevel=_LK_LEVELS,
            criteria=_LK_CRITERIA,
        )
        p1 = p1.reshape(-1, 2) + 0.5
        h, w = cur.shape[:2]
        ok = st.ravel().astype(bool)
        ok &= (p1[:, 0] > 1) & (p1[:, 0] < w - 1) & (p1[:, 1] > 1) & (p1[:, 1] < h - 1)
        if ok.any():
            self.last_shift_px = float(np.median(np.hypot(*(p1[ok] - self.xy[ok]).T)))
        self.xy = p1.astype(np.float32)
        self.seen = ok.copy()
        return self._close(~ok)

    def match(self, kps: Keypoints) -> tuple[IntArray, IntArray, BoolArray]:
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

    def add(self, kps: Keypoints, mask: BoolArray) -> IntArray:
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
        return np.arange(start, start + n_new, dtype=np.intp)

    def observe(
        self, idx: IntArray, xn: FloatArray, yn: FloatArray, pose: tuple[float, ...]
    ) -> None:
        """Add one frame's observations (normalised pixels) under its GPS/compass pose."""
        if len(idx) == 0:
            return
        n = len(idx)
        x, y, h, yaw = pose
        accumulate(
            self.ATA,
            self.ATb,
            idx,
            xn,
            yn,
            np.full(n, x),
            np.full(n, y),
            np.full(n, h),
            np.full(n, yaw),
        )
        self.n_obs[idx] += 1

    def positions(self, idx: IntArray) -> FloatArray:
        """Current least-squares world positions (M, 3) of some groups."""
        if len(idx) == 0:
            return np.zeros((0, 3))
        return solve_groups(self.ATA[idx], self.ATb[idx], self.params.height_prior_weight)

    def mean_desc(self, idx: IntArray) -> npt.NDArray[np.float32]:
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
        return out
