"""AlignParams validation and the telemetry prior's fall-backs."""

from __future__ import annotations

import math

import pytest

from skyquery.align.params import AlignParams
from skyquery.align.prior import PriorTracker
from skyquery.align.types import TelemetryFix
from skyquery.errors import ParamError


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"T_f": 0.0}, "T_f must be a finite number > 0"),
        ({"scale": 3.0}, r"scale must be in \(0, 2\]"),
        ({"min_inliers": 2}, "min_inliers must be >= 3"),
        ({"key_min_interval": 5, "key_max_interval": 2}, "key_max_interval must be >="),
        ({"sift_features": 1.5}, "sift_features must be an integer"),
        ({"key_min_tracked_frac": 1.5}, r"key_min_tracked_frac must be in \(0, 1\]"),
        ({"max_misses": -1}, "max_misses must be >= 0"),
    ],
)
def test_bad_params_are_rejected(kwargs: dict[str, float], match: str) -> None:
    """Each invalid setting fails eagerly with a message naming it."""
    with pytest.raises(ParamError, match=match):
        AlignParams(**kwargs)  # type: ignore[arg-type]


def test_missing_heading_comes_from_the_track() -> None:
    """Flying north at 10 m/s with no compass gives heading pi/2 and the reason."""
    pt = PriorTracker(AlignParams())
    for k in range(10):
        pr = pt.update(TelemetryFix(k * 0.1, 0.0, k * 1.0, 60.0, math.nan))
    assert pr.pose is not None and pr.pose.yaw_rad == pytest.approx(math.pi / 2, abs=1e-9)
    assert pr.problems == ("missing heading",) and not pr.usable


def test_gps_jump_is_replaced_by_dead_reckoning() -> None:
    """A 200 m jump after steady 10 m/s east flight keeps the dead-reckoned position."""
    pt = PriorTracker(AlignParams())
    for k in range(20):
        pt.update(TelemetryFix(k * 0.1, k * 1.0, 0.0, 60.0, 0.0))
    pr = pt.update(TelemetryFix(2.0, 220.0, 0.0, 60.0, 0.0))
    assert "GPS jump" in pr.problems
    assert pr.pose is not None and pr.pose.x_m == pytest.approx(20.0, abs=0.05)


def test_telemetry_gap_is_flagged_but_kept() -> None:
    """A fix interpolated across a 4 s gap keeps its position and says so."""
    pr = PriorTracker(AlignParams()).update(TelemetryFix(0.0, 1.0, 2.0, 60.0, 0.0, gap_s=4.0))
    assert pr.problems == ("telemetry gap of 4.0 s",)
    assert pr.pose is not None and (pr.pose.x_m, pr.pose.y_m) == (1.0, 2.0)
