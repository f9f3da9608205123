"""bench/align_speed.py: equal speed and equal accuracy from interpolated speed-accuracy curves,
on hand-made settings whose answers are worked out in each test."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "_bench_align_speed", ROOT / "bench" / "align_speed.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("_bench_align_speed", mod)
    spec.loader.exec_module(mod)
    return mod


speed = _load()


def test_pareto_front_drops_settings_beaten_on_both() -> None:
    """(2, 3.5) is slower and worse than (1, 3); (8, 1) is slower than (4, 1) for no gain;
    equal times keep the more accurate."""
    pts = [(4.0, 1.0), (1.0, 3.0), (2.0, 3.5), (8.0, 1.0), (4.0, 2.0)]
    assert speed.pareto_front(pts) == [(1.0, 3.0), (4.0, 1.0)]


def test_interpolation_is_a_straight_line_in_log_log() -> None:
    """Between (1 ms, 8 m) and (8 ms, 1 m) the curve is err = 8 / ms: at 2 ms 4 m, at 4 ms
    2 m; and the time for 2 m is 4 ms."""
    front = [(1.0, 8.0), (8.0, 1.0)]
    assert speed.error_at_time(front, 2.0) == (pytest.approx(4.0), "interpolated")
    assert speed.error_at_time(front, 4.0) == (pytest.approx(2.0), "interpolated")
    assert speed.time_at_error(front, 2.0) == (pytest.approx(4.0), "interpolated")
    # On a measured setting: its own values.
    assert speed.error_at_time(front, 1.0) == (8.0, "measured")
    assert speed.error_at_time(front, 8.0) == (1.0, "measured")
    assert speed.time_at_error(front, 1.0) == (8.0, "measured")
    assert speed.time_at_error(front, 8.0) == (1.0, "measured")


def test_three_settings_use_the_segment_that_holds_the_value() -> None:
    """(1, 4), (2, 2), (4, 1.5): 3 ms lies on the second segment, where
    log err = log 2 + log(3/2)/log 2 * log(1.5/2); 3 m on the first, where err = 4 / ms,
    so 4/3 ms."""
    front = [(1.0, 4.0), (2.0, 2.0), (4.0, 1.5)]
    want = math.exp(math.log(2.0) + math.log(1.5) / math.log(2.0) * math.log(0.75))
    e, how = speed.error_at_time(front, 3.0)
    assert how == "interpolated" and e == pytest.approx(want)
    assert speed.time_at_error(front, 3.0) == (pytest.approx(4.0 / 3.0), "interpolated")


def test_no_extrapolation_outside_the_measured_settings() -> None:
    """Faster than the fastest setting or more accurate than the most accurate: not reached.
    More time than the slowest setting needs: its error; a looser error than the fastest's:
    the fastest time (both bounds)."""
    front = [(1.0, 8.0), (8.0, 1.0)]
    assert speed.error_at_time(front, 0.5) == (None, "not reached")
    assert speed.time_at_error(front, 0.5) == (None, "not reached")
    assert speed.error_at_time(front, 100.0) == (1.0, "slowest setting (at most)")
    assert speed.time_at_error(front, 20.0) == (1.0, "fastest setting (at most)")


def _row(method: str, scale: float, ms: float, err: float) -> dict[str, Any]:
    return {"method": method, "scale_1080p": scale, "ms_per_frame": ms, "fps": 1000.0 / ms,
            "median_m": err}  # fmt: skip


def test_equal_speed_and_accuracy_of_fast_against_each_ortho_setting() -> None:
    """fast: 1 ms / 8 m and 8 ms / 1 m (err = 8 / ms). ortho-sift: 16 ms / 2 m and
    64 ms / 0.5 m.

    Against ortho at 16 ms: fast has more time than its slowest setting needs, so 1 m
    (0.5x the error, a bound); fast reaches 2 m in 4 ms, 4x as fast. Against ortho at
    64 ms / 0.5 m: fast's 1 m (2x the error); 0.5 m is not reached by fast.
    """
    rows = [_row("fast", 0.25, 1.0, 8.0), _row("fast", 1.0, 8.0, 1.0),
            _row("ortho-sift", 0.25, 16.0, 2.0), _row("ortho-sift", 1.0, 64.0, 0.5),
            _row("direct", 0.25, 0.1, 9.0)]  # fmt: skip
    eq = speed.equal_speed_and_accuracy(rows)
    assert eq["interpolation"] == speed.INTERPOLATION
    assert eq["fronts"]["fast"] == [{"ms_per_frame": 1.0, "median_m": 8.0},
                                    {"ms_per_frame": 8.0, "median_m": 1.0}]  # fmt: skip
    lo, hi = eq["fast_against_ortho"]
    assert lo["ortho"]["scale_1080p"] == 0.25
    assert lo["equal_speed"] == {"median_m": 1.0, "how": "slowest setting (at most)",
                                 "error_ratio": 0.5}  # fmt: skip
    assert lo["equal_accuracy"]["ms_per_frame"] == pytest.approx(4.0)
    assert lo["equal_accuracy"]["speed_ratio"] == pytest.approx(4.0)
    assert lo["equal_accuracy"]["how"] == "interpolated"
    assert hi["equal_speed"]["error_ratio"] == pytest.approx(2.0)
    assert hi["equal_accuracy"] == {"ms_per_frame": None, "how": "not reached",
                                    "speed_ratio": None}  # fmt: skip
    # The other way round: ortho-sift in fast's 1 ms is not reached; at fast's 8 m it
    # needs its fastest setting, 16 ms (fast is 1/16 of that: ratio 1/16, a bound).
    f1 = eq["ortho_against_fast"][0]
    assert f1["equal_speed"]["median_m"] is None
    assert f1["equal_accuracy"]["ms_per_frame"] == 16.0
    assert f1["equal_accuracy"]["speed_ratio"] == pytest.approx(1.0 / 16.0)
    assert f1["equal_accuracy"]["how"] == "fastest setting (at most)"
