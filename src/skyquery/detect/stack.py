"""Frames to the detector's input: each frame with its recent and long-term frames, aligned.

For frame j, :class:`FrameStacker` rescales the frame to the model's processing resolution
(``m_per_px``) and stacks it (9 channels, BGR each) with

* I_{j-dt}: the newest earlier frame at least ``dt_s`` older, and
* I_k: a long-term frame over the same ground, from :class:`LongTermMemory`,

both warped into frame j's pixels through the frames' poses (``H_img_to_world``: pixels to
ground metres, the alignment's estimate at inference), so that they align with I_j at
ground height, then corrected by the affine residual ECC image registration finds
(:func:`refine_warp`: the poses leave frames seconds apart misaligned by up to tens of
pixels, with rotation and scale in it). Where a warped frame does not cover I_j, I_j
itself shows through, which reads as "no change" there: the stack degrades to the
single-frame input, never to black.

Where I_k comes from: :class:`LongTermMemory` keeps, per ground cell of ``cell_m`` metres
(the cell of a frame's centre), the *earliest* frame seen over it. Frames of an earlier
flight over the same ground can be added first (:meth:`LongTermMemory.add`), and are then
the oldest; otherwise the same flight's first pass over the ground serves. Memory is
bounded: at most ``max_frames`` frames at processing resolution, the least recently used
cell dropped first.
"""

from __future__ import annotations

import math
from collections import OrderedDict, deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from skyquery.arrays import FloatArray, Image
from skyquery.errors import ParamError


@dataclass(frozen=True)
class StackParams:
    """How stacks are built.

    Parameters
    ----------
    m_per_px : float
        Processing resolution (metres per pixel on the ground).
    cell_px : int
        Processing sizes are rounded to a multiple of this (the network's stride).
    dt_s : float
        Age of the recent frame I_{j-dt}, seconds.
    long_gap_s : float
        Preferred least age of the long-term frame I_k, seconds.
    memory_cell_m : float
        Ground cell of the long-term memory, metres.
    max_frames : int
        Most frames the long-term memory holds.
    in_channels : int
        9 (the stack) or 3 (I_j alone; nothing is warped).
    refine : bool
        Refine each warp by the affine residual image registration finds (ECC,
        :func:`refine_warp`), after the poses: the fast aligner's poses leave the long-term
        frame misaligned by up to tens of pixels, which reads as change everywhere.
    """

    m_per_px: float
    cell_px: int = 4
    dt_s: float = 0.4
    long_gap_s: float = 20.0
    memory_cell_m: float = 15.0
    max_frames: int = 400
    in_channels: int = 9
    refine: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.m_per_px) and self.m_per_px > 0):
            raise ParamError(f"expected m_per_px > 0, got {self.m_per_px!r}")
        if not (math.isfinite(self.dt_s) and self.dt_s > 0):
            raise ParamError(f"expected dt_s > 0 seconds, got {self.dt_s!r}")
        if not (math.isfinite(self.long_gap_s) and self.long_gap_s >= 0):
            raise ParamError(f"expected long_gap_s >= 0 seconds, got {self.long_gap_s!r}")
        if not self.memory_cell_m > 0:
            raise ParamError(f"expected memory_cell_m > 0, got {self.memory_cell_m!r}")
        if self.max_frames < 1:
            raise ParamError(f"expected max_frames >= 1, got {self.max_frames!r}")
        if self.in_channels not in (3, 9):
            raise ParamError(f"expected in_channels 3 or 9, got {self.in_channels!r}")


@dataclass(frozen=True)
class Stack:
    """One frame's detector input.

    ``image`` is (H, W, C) uint8 at processing resolution; ``H_proc_to_world`` maps its
    pixels to ground metres; ``scale`` is processing pixels per full-resolution pixel.
    """

    frame_idx: int
    t: float
    image: Image
    H_proc_to_world: FloatArray
    scale: tuple[float, float]


@dataclass
class _Kept:
    t: float
    image: Image
    H_proc_to_world: FloatArray


def gsd_m(H_img_to_world: FloatArray, width_px: int, height_px: int) -> float:
    """Ground metres per pixel at the image centre through ``H_img_to_world``."""
    c = np.array([[width_px / 2, height_px / 2], [width_px / 2 + 1, height_px / 2]])
    g = apply_h(H_img_to_world, c)
    return float(np.hypot(*(g[1] - g[0])))


def apply_h(H: FloatArray, xy: FloatArray) -> FloatArray:
    """Apply a homography to (N, 2) points."""
    p = np.column_stack([xy, np.ones(len(xy))]) @ np.asarray(H, dtype=np.float64).T
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(p[:, :2] / p[:, 2:3], dtype=np.float64)


def processing_size(width_px: int, height_px: int, scale: float, cell_px: int) -> tuple[int, int]:
    """(w, h) of a frame at ``scale``, rounded to multiples of ``cell_px`` (at least one cell)."""
    w = max(cell_px, round(width_px * scale / cell_px) * cell_px)
    h = max(cell_px, round(height_px * scale / cell_px) * cell_px)
    return w, h


def resize_to(image: Image, width_px: int, height_px: int) -> Image:
    """``image`` resized to (``width_px``, ``height_px``), averaging when it shrinks.

    Shrinking by 2 or more goes by exact halvings (OpenCV's area average has a fast path
    for them: 5 ms for a 1080p frame, against 55 ms for an area average to an arbitrary
    size), then bilinear for the last factor, between 1/2 and 1.
    """
    img: np.ndarray = image
    while width_px * 2 <= img.shape[1] and height_px * 2 <= img.shape[0]:
        img = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)
    if (img.shape[1], img.shape[0]) != (width_px, height_px):
        img = cv2.resize(img, (width_px, height_px), interpolation=cv2.INTER_LINEAR)
    return np.asarray(img, dtype=np.uint8)


class LongTermMemory:
    """The earliest frame seen over each ground cell, bounded in count (see the module doc)."""

    def __init__(self, cell_m: float, max_frames: int) -> None:
        self.cell_m = cell_m
        self.max_frames = max_frames
        self._cells: OrderedDict[tuple[int, int], _Kept] = OrderedDict()

    def __len__(self) -> int:
        return len(self._cells)

    def _key(self, xy: FloatArray) -> tuple[int, int]:
        return (math.floor(xy[0] / self.cell_m), math.floor(xy[1] / self.cell_m))

    def add(self, t: float, image: Image, H_proc_to_world: FloatArray) -> None:
        """Offer a frame; it is kept when its centre's cell has no frame yet."""
        h, w = image.shape[:2]
        centre = apply_h(H_proc_to_world, np.array([[w / 2, h / 2]]))[0]
        if not np.all(np.isfinite(centre)):
            return
        key = self._key(centre)
        if key in self._cells:
            return
        self._cells[key] = _Kept(t, image, H_proc_to_world)
        while len(self._cells) > self.max_frames:
            self._cells.popitem(last=False)

    def pick(
        self, t: float, centre_xy: FloatArray, min_age_s: float, long_gap_s: float
    ) -> _Kept | None:
        """The long-term frame for a frame at ``t`` centred on ``centre_xy``.

        Among the cells around the centre, a frame at least ``long_gap_s`` old (the one
        nearest the centre) is preferred; else the oldest at least ``min_age_s`` old; else
        None.
        """
        kx, ky = self._key(centre_xy)
        best: tuple[float, _Kept] | None = None
        oldest: _Kept | None = None
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                kept = self._cells.get((kx + dx, ky + dy))
                if kept is None or t - kept.t < min_age_s:
                    continue
                self._cells.move_to_end((kx + dx, ky + dy))
                if t - kept.t >= long_gap_s:
                    h, w = kept.image.shape[:2]
                    c = apply_h(kept.H_proc_to_world, np.array([[w / 2, h / 2]]))[0]
                    d = float(np.hypot(*(c - centre_xy)))
                    if best is None or d < best[0]:
                        best = (d, kept)
                if oldest is None or kept.t < oldest.t:
                    oldest = kept
        return best[1] if best is not None else oldest


class FrameStacker:
    """Turns a flight's frames, in order, into :class:`Stack` inputs (streaming, bounded).

    Parameters
    ----------
    params : StackParams
    memory : LongTermMemory, optional
        Long-term frames, possibly pre-filled from an earlier flight; a new one otherwise.
    """

    def __init__(self, params: StackParams, memory: LongTermMemory | None = None) -> None:
        self.params = params
        # "is None", not "or": an empty memory (len 0) handed in to be filled must be kept.
        self.memory = (
            memory
            if memory is not None
            else LongTermMemory(params.memory_cell_m, params.max_frames)
        )
        self._recent: deque[_Kept] = deque()
        self._scale: float | None = None

    def scale_for(self, H_img_to_world: FloatArray, width_px: int, height_px: int) -> float:
        """Processing pixels per frame pixel: fixed by the flight's first frame with a pose."""
        if self._scale is None:
            g = gsd_m(H_img_to_world, width_px, height_px)
            if not (math.isfinite(g) and g > 0):
                raise ParamError(f"expected a pose with a finite ground resolution, got {g!r}")
            self._scale = g / self.params.m_per_px
        return self._scale

    def push(
        self, frame_idx: int, t: float, image: Image, H_img_to_world: FloatArray
    ) -> Stack | None:
        """The stack of one frame (BGR, full resolution); None for a frame without a pose."""
        H = np.asarray(H_img_to_world, dtype=np.float64)
        if not np.all(np.isfinite(H)):
            return None
        p = self.params
        h0, w0 = image.shape[:2]
        s = self.scale_for(H, w0, h0)
        w, h = processing_size(w0, h0, s, p.cell_px)
        sx, sy = w / w0, h / h0
        cur = resize_to(image, w, h)
        Hpw = H @ np.diag([1.0 / sx, 1.0 / sy, 1.0])
        if p.in_channels == 3:
            return Stack(frame_idx, t, cur, Hpw, (sx, sy))
        centre = apply_h(Hpw, np.array([[w / 2, h / 2]]))[0]
        recent = self._recent_for(t)
        lt = self.memory.pick(t, centre, p.dt_s, p.long_gap_s)
        Hwp = np.linalg.inv(Hpw)
        parts = [cur]
        for kept in (recent, lt):
            parts.append(cur if kept is None else _warp_into(kept, Hwp, cur, p.refine))
        self._recent.append(_Kept(t, cur, Hpw))
        self.memory.add(t, cur, Hpw)
        # cv2.merge interleaves the three frames 4x faster than np.concatenate on axis 2.
        image9 = np.asarray(cv2.merge(parts), dtype=np.uint8)
        return Stack(frame_idx, t, image9, Hpw, (sx, sy))

    def _recent_for(self, t: float) -> _Kept | None:
        dt = self.params.dt_s
        # Keep one frame older than dt (the one to use) and everything newer.
        while len(self._recent) >= 2 and t - self._recent[1].t >= dt:
            self._recent.popleft()
        if self._recent and t - self._recent[0].t >= dt * 0.5:
            return self._recent[0]
        return None


#: Pyramid levels (downscale factors) of the refinement, coarse to fine.
_REFINE_LEVELS = (8, 4)
#: Largest displacement of a frame corner the refinement may apply, processing pixels.
_REFINE_MAX_PX = 60.0


def refine_warp(cur: Image, kept: Image, M: FloatArray) -> FloatArray:
    """``M`` (kept's pixels to cur's) corrected by the affine residual ECC finds.

    The poses leave the frames a few pixels apart 0.4 s apart and up to tens of pixels
    several seconds apart, with rotation and scale in it (a translation alone does not
    fix the corners). ECC (affine, over the warped frame's valid area) runs on a pyramid
    at 1/8 then 1/4 of the processing size, initialised by the poses: a few milliseconds.
    ``M`` itself comes back when ECC does not converge or moves a corner implausibly far.
    """
    fine = _REFINE_LEVELS[-1]
    h, w = cur.shape[:2]
    size = (max(8, w // fine), max(8, h // fine))
    if min(size) < 48:  # too few pixels at the finest level to register: keep the poses
        return M
    ksize = (max(8, kept.shape[1] // fine), max(8, kept.shape[0] // fine))
    S = np.diag([w / size[0], h / size[1], 1.0])
    Sk = np.diag([kept.shape[1] / ksize[0], kept.shape[0] / ksize[1], 1.0])
    Ms = np.linalg.inv(S) @ M @ Sk
    g_cur = cv2.resize(cv2.cvtColor(cur, cv2.COLOR_BGR2GRAY), size, interpolation=cv2.INTER_AREA)
    g_k = cv2.resize(cv2.cvtColor(kept, cv2.COLOR_BGR2GRAY), ksize, interpolation=cv2.INTER_AREA)
    c = g_cur.astype(np.float32)
    wk = cv2.warpPerspective(g_k, Ms, size, flags=cv2.INTER_LINEAR).astype(np.float32)
    valid = cv2.warpPerspective(np.full(ksize[::-1], 255, np.uint8), Ms, size,
                                flags=cv2.INTER_NEAREST)  # fmt: skip
    valid = cv2.erode(valid, np.ones((3, 3), np.uint8))
    if np.count_nonzero(valid) < valid.size // 10:
        return M
    W = np.eye(2, 3, dtype=np.float32)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 25, 1e-4)
    for lvl in _REFINE_LEVELS:
        f = lvl // fine
        if lvl != fine and min(size) // f < 48:  # too coarse to hold texture: skip it
            continue
        sz = (max(8, size[0] // f), max(8, size[1] // f))
        cc = cv2.resize(c, sz, interpolation=cv2.INTER_AREA) if f > 1 else c
        ww = cv2.resize(wk, sz, interpolation=cv2.INTER_AREA) if f > 1 else wk
        mm = cv2.resize(valid, sz, interpolation=cv2.INTER_NEAREST) if f > 1 else valid
        W0 = W.copy()
        W0[:, 2] /= f
        try:
            _, Wl = cv2.findTransformECC(cc, ww, W0, cv2.MOTION_AFFINE, crit, mm, 3)
        except cv2.error:  # no convergence (too little overlap or texture)
            if lvl == fine:
                return M  # keep the poses
            continue  # a coarse level may lack texture: the finer one starts from W
        W = np.asarray(Wl, np.float32).copy()
        W[:, 2] *= f
    # ww(W x) = cc(x) at the fine level: in processing pixels W_full = S W S^-1, and the
    # refined map sends kept's pixels through M then W_full^-1.
    W_full = S @ np.vstack([W.astype(np.float64), [0.0, 0.0, 1.0]]) @ np.linalg.inv(S)
    corners = np.array([[0, 0], [w, 0], [0, h], [w, h]], np.float64)
    moved = apply_h(W_full, corners) - corners
    if not np.all(np.isfinite(moved)) or np.hypot(*moved.T).max() > _REFINE_MAX_PX:
        return M
    return np.asarray(np.linalg.inv(W_full) @ M, np.float64)


def _warp_into(kept: _Kept, H_world_to_proc: FloatArray, cur: Image, refine: bool) -> Image:
    """``kept`` warped into the current frame's pixels, the current frame where it has none."""
    M = H_world_to_proc @ kept.H_proc_to_world
    h, w = cur.shape[:2]
    if refine:
        M = refine_warp(cur, kept.image, M)
    dst = cur.copy()
    cv2.warpPerspective(
        kept.image, M, (w, h), dst=dst, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT
    )
    return dst


def stacks(
    frames: Iterable[tuple[int, float, Image, FloatArray]],
    params: StackParams,
    memory: LongTermMemory | None = None,
) -> Iterator[Stack]:
    """Stacks of ``(frame_idx, t, image, H_img_to_world)`` in flight order (frames without a
    pose are skipped, but never break the chain of the others)."""
    st = FrameStacker(params, memory)
    for fi, t, img, H in frames:
        s = st.push(fi, t, img, H)
        if s is not None:
            yield s
