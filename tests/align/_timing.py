"""Side-by-side timing of aligners on one frame stream, interleaved chunk by chunk, for
the ``bench/align_*.py`` scripts and their tests.

It is benchmark and test code, not part of the package: the bench imports it from here (it
puts ``tests/align`` on its path). Why the timing is interleaved, and what sequential
timing gave, is in docs/align.md ("Timing: interleaved, per chunk").

Timing one method after the other on a shared machine measures the machine's load as
much as the method. Here the stream is cut into chunks of ``chunk_frames`` frames and
every aligner ("lane") pushes each chunk in turn, the order rotating from chunk to chunk
(AB, BA, AB, ...), so that all lanes see the same load within a few seconds of each
other. Each lane's time per frame is measured per chunk; the medians over chunks, their
spread, and the median of the per-chunk ratios are what a benchmark quotes.

A lane may take only every ``every``-th frame (a baseline without temporal state, such
as OrthoimageSIFT, is timed on a sample of the frames) or only the first ``limit``
frames (a slow method with temporal state, timed on a prefix).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from skyquery.align.types import FramePose, Image, TelemetryFix
from skyquery.arrays import FloatArray
from skyquery.errors import ParamError

#: One frame of a stream: ``(frame_idx, t, image, fix)``.
StreamFrame = tuple[int, float, Image | None, TelemetryFix]
PushFn = Callable[[int, float, Image | None, TelemetryFix], FramePose]


@dataclass(frozen=True)
class Lane:
    """One aligner in an interleaved timing.

    Parameters
    ----------
    name : str
        The lane's name (the method), unique within a timing.
    push : callable
        ``push(frame_idx, t, image, fix) -> FramePose`` (an aligner's ``push``).
    every : int
        Take every ``every``-th frame of the stream (frame indices divisible by it).
    limit : int, optional
        Take only frames with an index below ``limit``.
    """

    name: str
    push: PushFn
    every: int = 1
    limit: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.every, bool) or not isinstance(self.every, int) or self.every < 1:
            raise ParamError(f"Lane.every must be an integer >= 1, got {self.every!r}")
        if self.limit is not None and (
            isinstance(self.limit, bool) or not isinstance(self.limit, int) or self.limit < 1
        ):
            raise ParamError(f"Lane.limit must be None or an integer >= 1, got {self.limit!r}")

    def takes(self, frame_idx: int) -> bool:
        """Whether this lane pushes the frame."""
        return frame_idx % self.every == 0 and (self.limit is None or frame_idx < self.limit)


@dataclass
class LaneTiming:
    """What one lane did: its outputs and its time per frame, chunk by chunk.

    ``chunk_s_per_frame[c]`` is the lane's busy time per frame in chunk ``c`` (NaN for
    chunks in which it took no frame).
    """

    name: str
    chunk_s_per_frame: FloatArray
    busy_s: float
    outputs: list[FramePose] = field(default_factory=list)

    @property
    def frames(self) -> int:
        """Frames pushed."""
        return len(self.outputs)

    def ms_per_frame(self, q: float = 50.0) -> float:
        """The ``q``-th percentile over chunks of the time per frame, in milliseconds."""
        v = self.chunk_s_per_frame[np.isfinite(self.chunk_s_per_frame)]
        return float(1000.0 * np.percentile(v, q)) if len(v) else float("nan")

    def summary(self) -> dict[str, Any]:
        """Median and quartiles over chunks (ms per frame), frames, chunks, busy time."""
        ok = np.isfinite(self.chunk_s_per_frame)
        med = self.ms_per_frame(50.0)
        return {
            "ms_per_frame": med,
            "ms_per_frame_q25": self.ms_per_frame(25.0),
            "ms_per_frame_q75": self.ms_per_frame(75.0),
            "fps": 1000.0 / med if med > 0 else float("inf"),
            "chunks": int(ok.sum()),
            "frames": self.frames,
            "busy_s": self.busy_s,
        }


def time_interleaved(
    frames: Iterable[StreamFrame],
    lanes: Sequence[Lane],
    chunk_frames: int = 30,
    clock: Callable[[], float] = time.perf_counter,
) -> dict[str, LaneTiming]:
    """Push a stream through several aligners chunk by chunk, timing each push.

    Chunk ``c`` is pushed lane by lane starting with lane ``c mod len(lanes)``, so that
    every lane goes first equally often. A chunk is held in memory while its lanes run,
    so the frames of a chunk must not share one buffer (copy a renderer's reused image).

    Parameters
    ----------
    frames : iterable of (frame_idx, t, image, fix)
        The stream, in order.
    lanes : sequence of Lane
        The aligners; names must be unique.
    chunk_frames : int
        Frames per chunk.
    clock : callable
        Seconds (``time.perf_counter``; a fake clock in tests).

    Returns
    -------
    dict of str to LaneTiming
        One entry per lane, in the order of ``lanes``.

    Examples
    --------
    >>> from skyquery.align import DirectGeoRef
    >>> from skyquery.geo.camera import Intrinsics
    >>> a = DirectGeoRef(Intrinsics.from_fov(64, 36, 60.0))
    >>> fix = TelemetryFix(0.0, 0.0, 0.0, 60.0, 0.0)
    >>> out = time_interleaved([(k, 0.1 * k, None, fix) for k in range(4)], [Lane("d", a.push)], 2)
    >>> out["d"].frames, len(out["d"].chunk_s_per_frame)
    (4, 2)
    """
    if isinstance(chunk_frames, bool) or not isinstance(chunk_frames, int) or chunk_frames < 1:
        raise ParamError(f"chunk_frames must be an integer >= 1, got {chunk_frames!r}")
    if not lanes:
        raise ParamError("time_interleaved needs at least one lane, got none")
    names = [lane.name for lane in lanes]
    if len(set(names)) != len(names):
        raise ParamError(f"lane names must be unique, got {names}")
    out = {lane.name: LaneTiming(lane.name, np.zeros(0), 0.0) for lane in lanes}
    per_chunk: dict[str, list[float]] = {lane.name: [] for lane in lanes}
    it = iter(frames)
    c = 0
    while True:
        chunk = []
        for fr in it:
            chunk.append(fr)
            if len(chunk) == chunk_frames:
                break
        if not chunk:
            break
        start = c % len(lanes)
        for lane in (*lanes[start:], *lanes[:start]):
            res = out[lane.name]
            busy, n = 0.0, 0
            for k, t, img, fix in chunk:
                if not lane.takes(k):
                    continue
                c0 = clock()
                res.outputs.append(lane.push(k, t, img, fix))
                busy += clock() - c0
                n += 1
            res.busy_s += busy
            per_chunk[lane.name].append(busy / n if n else float("nan"))
        c += 1
        if len(chunk) < chunk_frames:
            break
    for name, v in per_chunk.items():
        out[name].chunk_s_per_frame = np.asarray(v, dtype=np.float64)
    return out


def chunk_ratio(slow: LaneTiming, fast: LaneTiming) -> dict[str, float]:
    """How many times faster ``fast`` is than ``slow``, chunk by chunk (paired).

    Returns the median, quartiles, min and max over the chunks in which both lanes took
    frames, and the ratio of the two lanes' medians over chunks.
    """
    a, b = slow.chunk_s_per_frame, fast.chunk_s_per_frame
    n = min(len(a), len(b))
    r = a[:n] / b[:n]
    r = r[np.isfinite(r)]
    if len(r) == 0:
        nan = float("nan")
        return {"median": nan, "q25": nan, "q75": nan, "min": nan, "max": nan, "of_medians": nan}
    return {
        "median": float(np.median(r)),
        "q25": float(np.percentile(r, 25)),
        "q75": float(np.percentile(r, 75)),
        "min": float(r.min()),
        "max": float(r.max()),
        "of_medians": slow.ms_per_frame() / fast.ms_per_frame(),
    }
