"""Tests for the flight model: columnar telemetry and the flight record."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skyquery.errors import FlightFormatError, TelemetryError
from skyquery.flight.model import Flight, Telemetry
from skyquery.geo.camera import Intrinsics
from skyquery.geo.crs import Region


def _tel(n: int = 4) -> Telemetry:
    t = 1_600_000_000.0 + np.arange(n, dtype=float)
    return Telemetry.from_columns(
        t=t,
        lon=8.0 + 1e-5 * np.arange(n),
        lat=np.full(n, 50.0),
        alt_m=np.full(n, 60.0),
        yaw_deg=[0.0, 90.0, float("nan"), 270.0][:n],
        extra={"speed_mps": np.arange(n, dtype=float)},
        source="test",
    )


def test_from_columns_sorts_and_drops_duplicate_times() -> None:
    """Rows are sorted by time and a repeated time keeps its first row."""
    tel = Telemetry.from_columns(
        t=[3.0, 1.0, 2.0, 1.0], lon=[3, 1, 2, 9], lat=[0, 0, 0, 0], alt_m=[1, 1, 1, 1]
    )
    assert tel.t.tolist() == [1.0, 2.0, 3.0]
    assert tel.lon.tolist() == [1.0, 2.0, 3.0]
    assert not tel.has_yaw


def test_yaw_rad_is_ccw_from_east() -> None:
    """yaw_rad converts DJI yaw to the internal heading, NaN where unknown."""
    yaw = _tel().yaw_rad()
    assert yaw[0] == pytest.approx(math.pi / 2)
    assert yaw[1] == pytest.approx(0.0)
    assert math.isnan(yaw[2])
    assert yaw[3] == pytest.approx(math.pi)


def test_selection_and_shift() -> None:
    """Mask selection keeps columns aligned; shifted moves only the times."""
    tel = _tel()
    sub = tel[tel.extra["speed_mps"] >= 2]
    assert len(sub) == 2 and sub.extra["speed_mps"].tolist() == [2.0, 3.0]
    assert sub.lon[0] == pytest.approx(8.00002)
    moved = tel.shifted(-10.0)
    assert moved.span_s == (tel.t[0] - 10.0, tel.t[-1] - 10.0)
    np.testing.assert_array_equal(moved.lat, tel.lat)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"t": [0, 1], "lon": [0], "lat": [0, 0], "alt_m": [0, 0]}, r"'lon' must have 2 rows"),
        (
            {"t": [0, 1], "lon": [0, 0], "lat": [0, 0], "alt_m": [0, 0], "extra": {"v": [1]}},
            r"'v' must have 2 rows",
        ),
    ],
)
def test_bad_columns(kwargs: dict, match: str) -> None:  # type: ignore[type-arg]
    """Columns of the wrong length are rejected, naming the column."""
    with pytest.raises(TelemetryError, match=match):
        Telemetry.from_columns(**kwargs)


def test_unsorted_direct_construction_rejected() -> None:
    """The raw constructor refuses decreasing times (from_columns would sort them)."""
    z = np.zeros(2)
    with pytest.raises(TelemetryError, match=r"strictly increasing in x\.SRT"):
        Telemetry(t=np.array([2.0, 1.0]), lon=z, lat=z, alt_m=z, yaw_deg=z, source="x.SRT")


def test_empty_span_raises() -> None:
    """An empty table has no time span."""
    with pytest.raises(TelemetryError, match="has no samples"):
        Telemetry.empty().span_s  # noqa: B018


def test_flight_json_round_trip() -> None:
    """A Flight survives to_dict/from_dict with region, camera and offsets."""
    f = Flight(
        id="f1",
        drone="sim-0",
        region=Region("city", 8.68, 50.11),
        camera=Intrinsics.from_fov(1920, 1080, 63.0),
        start_t=1_700_000_000.5,
        fps=30.0,
        telemetry_offset_s=-1.25,
    )
    g = Flight.from_dict(f.to_dict())
    assert (g.id, g.drone, g.region, g.start_t, g.fps, g.telemetry_offset_s) == (
        "f1",
        "sim-0",
        Region("city", 8.68, 50.11),
        1_700_000_000.5,
        30.0,
        -1.25,
    )
    assert g.camera.fov_x_deg == pytest.approx(63.0)


@pytest.mark.parametrize(
    ("d", "err", "match"),
    [
        ({"region": {}, "camera": {}, "start_t": 0}, FlightFormatError, r"expected a 'id' field"),
        (
            {"id": "a", "region": {"lon": 1}, "camera": {}, "start_t": 0},
            FlightFormatError,
            r"numeric 'lon' and 'lat'",
        ),
        (
            {
                "id": "a/b",
                "region": {"lon": 1, "lat": 2},
                "camera": {"width": 4, "height": 3, "fov_x_deg": 60},
                "start_t": 0,
            },
            FlightFormatError,
            r"flight.json: flight id must be non-empty without '/'",
        ),
    ],
)
def test_bad_flight_json(d: dict, err: type, match: str) -> None:  # type: ignore[type-arg]
    """A malformed flight.json names the missing or bad field."""
    with pytest.raises(err, match=match):
        Flight.from_dict(d)
