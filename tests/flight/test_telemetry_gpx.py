"""GPX reader: track points, absolute ele to height above take-off, course, bad files."""

from __future__ import annotations

import calendar
import math
from pathlib import Path

import pytest

from skyquery.errors import TelemetryError, TelemetryWarning
from skyquery.flight.telemetry import read_gpx

T0 = calendar.timegm((2015, 10, 16, 13, 23, 30, 0, 0, 0))


def test_track_points_of_all_segments(test_data: Path) -> None:
    """Three points in two segments; the waypoint is ignored; alt_m is ele minus the first ele."""
    tel = read_gpx(test_data / "telemetry_track.gpx")
    assert tel.t.tolist() == [T0, T0 + 1.5, T0 + 10.0]
    assert tel.lat.tolist() == [41.5, 41.5001, 41.5002]
    assert tel.lon.tolist() == [-83.7, -83.7, -83.7001]
    assert tel.alt_m.tolist() == [0.0, 20.5, 120.0]
    assert tel.extra["abs_alt_m"].tolist() == [182.0, 202.5, 302.0]
    assert not tel.has_yaw


def test_ground_altitude_parameter(test_data: Path) -> None:
    """A given take-off altitude replaces the first-point rule."""
    tel = read_gpx(test_data / "telemetry_track.gpx", ground_alt_m=180.0)
    assert tel.alt_m.tolist() == [2.0, 22.5, 122.0]


def test_gpx10_course_speed_and_untimed_point(test_data: Path) -> None:
    """GPX 1.0 course becomes yaw, speed an extra; a point without time is skipped and warned."""
    with pytest.warns(TelemetryWarning, match=r"gpx10_course\.gpx: skipped 1 of 3 .*\(points 3\)"):
        tel = read_gpx(test_data / "telemetry_gpx10_course.gpx")
    t0 = calendar.timegm((2020, 1, 1, 0, 0, 0, 0, 0, 0))
    assert tel.t.tolist() == [t0, t0 + 2.0]
    assert tel.yaw_deg.tolist() == [350.5, 10.0]
    assert tel.extra["speed_mps"].tolist() == [4.2, 4.4]
    assert float(tel.alt_m[0]) == 0.0 and math.isnan(float(tel.alt_m[1]))


@pytest.mark.parametrize(
    ("name", "match"),
    [
        (
            "telemetry_gpx_no_points.gpx",
            r"no_points\.gpx: expected GPX track points with times, "
            r"found no track points",
        ),
        ("telemetry_gpx_broken_xml.gpx", r"broken_xml\.gpx: expected GPX XML, found a parse error"),
    ],
)
def test_bad_gpx_raises(test_data: Path, name: str, match: str) -> None:
    """A GPX without track points or with broken XML raises TelemetryError naming the file."""
    with pytest.raises(TelemetryError, match=match):
        read_gpx(test_data / name)
