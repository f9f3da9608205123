"""Tests for the region frame (lon/lat <-> local metres) and heading conversions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Geod

from skyquery.errors import GeoError
from skyquery.geo.crs import (
    Region,
    wrap_angle_rad,
    yaw_deg_cw_north_to_rad_ccw_east,
    yaw_rad_ccw_east_to_deg_cw_north,
)

GEOD = Geod(ellps="WGS84")


def test_anchor_is_origin() -> None:
    """The region's anchor maps to (0, 0) in the local frame."""
    r = Region("frankfurt", 8.6821, 50.1109)
    x, y = r.to_local(8.6821, 50.1109)
    assert abs(float(x)) < 1e-9 and abs(float(y)) < 1e-9


def test_axes_point_east_and_north() -> None:
    """A point due north of the anchor has x = 0, y = geodesic distance; east likewise."""
    r = Region("r", 8.0, 50.0)
    lon_n, lat_n, _ = GEOD.fwd(8.0, 50.0, 0.0, 500.0)
    lon_e, lat_e, _ = GEOD.fwd(8.0, 50.0, 90.0, 300.0)
    x, y = r.to_local([lon_n, lon_e], [lat_n, lat_e])
    np.testing.assert_allclose(x, [0.0, 300.0], atol=1e-6)
    np.testing.assert_allclose(y, [500.0, 0.0], atol=1e-6)


def test_distances_match_geodesic() -> None:
    """Local distances near the anchor equal WGS84 geodesic distances within 1 mm per km."""
    r = Region("r", -83.55, 41.65)
    rng = np.random.default_rng(0)
    lon = -83.55 + rng.uniform(-0.01, 0.01, 50)
    lat = 41.65 + rng.uniform(-0.01, 0.01, 50)
    x, y = r.to_local(lon, lat)
    _, _, d = GEOD.inv(np.full(50, -83.55), np.full(50, 41.65), lon, lat)
    np.testing.assert_allclose(np.hypot(x, y), d, rtol=1e-6)


@settings(max_examples=50, deadline=None)
@given(
    st.floats(-179.0, 179.0),
    st.floats(-80.0, 80.0),
    st.floats(-2000.0, 2000.0),
    st.floats(-2000.0, 2000.0),
)
def test_round_trip_local_lonlat(lon0: float, lat0: float, x: float, y: float) -> None:
    """local -> lon/lat -> local returns the same metres within a millimetre.

    PROJ's aeqd snaps points within 1e-10 rad (0.6 mm) of the centre onto it, so
    a micrometre bound fails right at the anchor; a millimetre is far below GPS.
    """
    r = Region("r", lon0, lat0)
    lon, lat = r.to_lonlat([x], [y])
    x2, y2 = r.to_local(lon, lat)
    assert abs(x2[0] - x) < 1e-3 and abs(y2[0] - y) < 1e-3


@pytest.mark.parametrize(
    ("lon", "lat", "match"),
    [
        (200.0, 10.0, r"anchor_lon must be in \[-180, 180\], got 200.0"),
        (10.0, 90.0, r"anchor_lat must be in \(-90, 90\), got 90.0"),
        (float("nan"), 10.0, r"anchor_lon must be in"),
    ],
)
def test_bad_anchor(lon: float, lat: float, match: str) -> None:
    """An anchor outside WGS84's range is rejected with the value in the message."""
    with pytest.raises(GeoError, match=match):
        Region("r", lon, lat)


def test_shape_mismatch() -> None:
    """lon and lat of different shapes are rejected."""
    with pytest.raises(GeoError, match=r"one shape, got \(2,\) and \(3,\)"):
        Region("r", 0.0, 0.0).to_local([0.0, 1.0], [0.0, 1.0, 2.0])


@pytest.mark.parametrize(
    ("yaw_deg", "alpha"),
    [(0.0, math.pi / 2), (90.0, 0.0), (180.0, -math.pi / 2), (270.0, math.pi), (45.0, math.pi / 4)],
)
def test_dji_yaw_to_heading(yaw_deg: float, alpha: float) -> None:
    """DJI yaw (CW from north) maps to the internal heading (CCW from east) and back."""
    assert yaw_deg_cw_north_to_rad_ccw_east(yaw_deg) == pytest.approx(alpha)
    assert yaw_rad_ccw_east_to_deg_cw_north(alpha) == pytest.approx(yaw_deg % 360.0)


def test_unknown_yaw_stays_nan() -> None:
    """A missing heading (NaN) stays NaN through the conversion."""
    assert np.isnan(yaw_deg_cw_north_to_rad_ccw_east(float("nan")))


def test_wrap_angle() -> None:
    """Angles wrap into (-pi, pi]."""
    np.testing.assert_allclose(
        wrap_angle_rad([3 * math.pi, -math.pi, 0.5, -3.5]),
        [math.pi, math.pi, 0.5, -3.5 + 2 * math.pi],
    )
