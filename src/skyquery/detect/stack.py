"""Frames to the detector's input: each frame with its recent and long-term frames, aligned.

For frame j, :class:`FrameStacker` rescales the frame to the model's processing resolution
(``m_per_px``) and stacks it (9 channels, BGR each) with

* I_{j-dt}: the newest earlier frame at least ``dt_s`` older, and
* I_k: a long-term frame over the same ground, from :class:`LongTermMemory`,

both warped into frame j's pixels through the frames' poses (``H_img_to_world``: pixels to
ground metres, the alignment's estimate at inference), so that they align with I_j at
ground height (optionally, ``refine``, shifted by the residual translation ECC image
registration finds: with the fast aligner's poses it is about 1 px at 0.08 m/px, so the
default leaves it off). Where a warped frame does not cover I_j, I_j itself shows through, which
reads as "no change" there: the stack degrades to the single-frame input, never to black.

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
        Refine each warp by the residual shift image registration finds (ECC), after the
        poses. Off by default: with the fast aligner's poses the residual is about 1 px at
        0.08 m/px (a tenth of a pedestrian), and ECC costs more than the network.
    """

    m_per_px: float
    cell_px: int = 4
    dt_s: float = 0.4
    long_gap_s: float = 20.0
    memory_cell_m: float = 15.0
    max_frames: int = 400
    in_channels: int = 9
    refine: bool = False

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


#: Pyramid levels (downscale factors) of the residual-shift refinement, coarse to fine.
_REFINE_LEVELS = (4, 2)
#: Largest residual shift the refinement may apply, processing pixels.
_REFINE_MAX_PX = 40.0


def residual_shift(cur: Image, warped: Image, mask: Image) -> FloatArray:
    """The shift ``d`` (pixels) with ``warped(x + d) ≈ cur(x)``, by ECC over the valid mask.

    The poses leave a residual misalignment of a few pixels between frames 0.4 s apart
    (the aligner's relative error); a translation removes most of it. Zero when ECC does
    not converge or the shift is implausibly large.
    """
    d = np.zeros(2)
    g_cur = cv2.cvtColor(cur, cv2.COLOR_BGR2GRAY)
    g_w = cv2.cvtColor(warped, cv2.COLOR_BGR2GRAY)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 1e-3)
    for lvl in _REFINE_LEVELS:
        size = (max(8, cur.shape[1] // lvl), max(8, cur.shape[0] // lvl))
        c = cv2.resize(g_cur, size, interpolation=cv2.INTER_AREA).astype(np.float32)
        w = cv2.resize(g_w, size, interpolation=cv2.INTER_AREA).astype(np.float32)
        m = cv2.resize(mask, size, interpolation=cv2.INTER_NEAREST)
        W0 = np.array([[1, 0, d[0] / lvl], [0, 1, d[1] / lvl]], np.float32)
        try:
            _, W = cv2.findTransformECC(c, w, W0, cv2.MOTION_TRANSLATION, crit, m, 5)
        except cv2.error:  # no convergence (too little overlap or texture): keep the poses
            return np.zeros(2)
        d = np.asarray(W, dtype=np.float64)[:, 2] * lvl
    return d if float(np.hypot(*d)) <= _REFINE_MAX_PX else np.zeros(2)


def _warp_into(kept: _Kept, H_world_to_proc: FloatArray, cur: Image, refine: bool) -> Image:
    """``kept`` warped into the current frame's pixels, the current frame where it has none."""
    M = H_world_to_proc @ kept.H_proc_to_world
    h, w = cur.shape[:2]
    if refine:
        first = cv2.warpPerspective(kept.image, M, (w, h), flags=cv2.INTER_LINEAR)
        valid = cv2.warpPerspective(
            np.full(kept.image.shape[:2], 255, np.uint8), M, (w, h), flags=cv2.INTER_NEAREST
        )
        valid = cv2.erode(valid, np.ones((5, 5), np.uint8))
        if np.count_nonzero(valid) > valid.size // 10:
            d = residual_shift(cur, np.asarray(first, np.uint8), np.asarray(valid, np.uint8))
            M = np.array([[1.0, 0.0, -d[0]], [0.0, 1.0, -d[1]], [0.0, 0.0, 1.0]]) @ M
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
