"""Interleaved side-by-side timing of aligners, on a fake clock."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from skyquery.align.types import FramePose, TelemetryFix
from skyquery.errors import ParamError

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _timing import Lane, chunk_ratio, time_interleaved

FIX = TelemetryFix(0.0, 0.0, 0.0, 60.0, 0.0)


class FakeClock:
    """A clock that moves only when a fake aligner works; ``load`` scales the work."""

    def __init__(self) -> None:
        self.now = 0.0
        self.load = 1.0

    def __call__(self) -> float:
        return self.now


def fake_lane(name: str, cost_s: float, clock: FakeClock, log: list[tuple[str, int]], **kw):  # type: ignore[no-untyped-def]
    def push(k: int, t: float, img: object, fix: TelemetryFix) -> FramePose:
        log.append((name, k))
        clock.now += cost_s * clock.load
        return FramePose(k, t, None, np.full((3, 3), np.nan), 0.0, "fake", name)

    return Lane(name, push, **kw)


def _stream(n: int):  # type: ignore[no-untyped-def]
    return [(k, float(k), None, FIX) for k in range(n)]


def test_chunks_run_lane_by_lane_with_rotating_order() -> None:
    """5 frames in chunks of 2: A0 A1 B0 B1, then B2 B3 A2 A3, then A4 B4."""
    clock, log = FakeClock(), []
    lanes = [fake_lane("A", 1.0, clock, log), fake_lane("B", 3.0, clock, log)]
    out = time_interleaved(_stream(5), lanes, 2, clock)
    assert log == [
        ("A", 0), ("A", 1), ("B", 0), ("B", 1),
        ("B", 2), ("B", 3), ("A", 2), ("A", 3),
        ("A", 4), ("B", 4),
    ]  # fmt: skip
    assert out["A"].chunk_s_per_frame.tolist() == [1.0, 1.0, 1.0]
    assert out["B"].chunk_s_per_frame.tolist() == [3.0, 3.0, 3.0]
    assert [f.frame_idx for f in out["B"].outputs] == [0, 1, 2, 3, 4]
    assert out["A"].busy_s == 5.0 and out["B"].busy_s == 15.0


def test_every_and_limit_select_the_frames_a_lane_times() -> None:
    """every=3 takes frames 0, 3, 6; limit=4 takes 0-3; a chunk without frames is NaN."""
    clock, log = FakeClock(), []
    lanes = [
        fake_lane("fast", 1.0, clock, log),
        fake_lane("ortho", 10.0, clock, log, every=3),
        fake_lane("noflow", 5.0, clock, log, limit=4),
    ]
    out = time_interleaved(_stream(8), lanes, 4, clock)
    assert [f.frame_idx for f in out["ortho"].outputs] == [0, 3, 6]
    assert [f.frame_idx for f in out["noflow"].outputs] == [0, 1, 2, 3]
    assert out["ortho"].chunk_s_per_frame.tolist() == [10.0, 10.0]
    nf = out["noflow"].chunk_s_per_frame
    assert nf[0] == 5.0 and math.isnan(nf[1])
    assert out["noflow"].summary()["chunks"] == 1


def test_per_chunk_ratio_is_immune_to_a_load_change() -> None:
    """Load x3 from t = 10 s: interleaved chunks give the true 4x, sequential runs give 2x."""

    def lanes(clock: FakeClock, log: list[tuple[str, int]]) -> list[Lane]:
        def loaded(lane: Lane) -> Lane:
            def push(k: int, t: float, img: object, fix: TelemetryFix) -> FramePose:
                clock.load = 1.0 if clock.now < 10.0 else 3.0
                return lane.push(k, t, img, fix)

            return Lane(lane.name, push)

        return [
            loaded(fake_lane("slow", 4.0, clock, log)),
            loaded(fake_lane("fast", 1.0, clock, log)),
        ]

    clock, log = FakeClock(), []
    out = time_interleaved(_stream(4), lanes(clock, log), 2, clock)
    r = chunk_ratio(out["slow"], out["fast"])
    assert r["median"] == r["min"] == r["max"] == 4.0
    assert out["fast"].chunk_s_per_frame.tolist() == [1.0, 3.0]
    clock, log = FakeClock(), []
    slow, fast = lanes(clock, log)
    seq_slow = time_interleaved(_stream(4), [slow], 4, clock)["slow"]
    seq_fast = time_interleaved(_stream(4), [fast], 4, clock)["fast"]
    assert seq_slow.busy_s / seq_fast.busy_s == 2.0  # (4 + 4 + 4 + 12) / (4 x 3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"chunk_frames": 0}, "chunk_frames must be an integer >= 1, got 0"),
        ({"chunk_frames": True}, "chunk_frames must be an integer >= 1, got True"),
        ({"lanes": []}, "needs at least one lane"),
        ({"lanes": "dup"}, r"lane names must be unique, got \['a', 'a'\]"),
    ],
)
def test_bad_timing_arguments_are_refused(kwargs, match) -> None:  # type: ignore[no-untyped-def]
    """Chunk size, empty lanes and duplicate names fail with a message naming the fault."""
    clock, log = FakeClock(), []
    lanes = [fake_lane("a", 1.0, clock, log)]
    if kwargs.get("lanes") == "dup":
        kwargs = {"lanes": lanes * 2}
    args = {"lanes": lanes, "chunk_frames": 2, **kwargs}
    with pytest.raises(ParamError, match=match):
        time_interleaved(_stream(3), args["lanes"], args["chunk_frames"], clock)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"every": 0}, "Lane.every must be an integer >= 1, got 0"),
        ({"limit": 0}, "Lane.limit must be None or an integer >= 1, got 0"),
    ],
)
def test_bad_lanes_are_refused(kwargs, match) -> None:  # type: ignore[no-untyped-def]
    """A lane's sampling must be a positive integer."""
    with pytest.raises(ParamError, match=match):
        Lane("x", lambda *a: None, **kwargs)  # type: ignore[arg-type,return-value]
