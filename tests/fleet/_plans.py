"""Route files for the fleet tests: a small survey near a fixed anchor."""

from __future__ import annotations

from skyquery.fleet.geofence import Geofence
from skyquery.fleet.routefile import FlightPlan, Waypoint
from skyquery.geo.crs import Region

ANCHOR = (-83.5380, 41.6530)
REGION = Region("test", *ANCHOR)


def plan(
    drone: str = "d1",
    points_m: tuple[tuple[float, float], ...] = ((40.0, 0.0), (40.0, 40.0)),
    *,
    alt_m: float = 20.0,
    speed_mps: float = 8.0,
    radius_m: float = 500.0,
    dwell_s: float = 0.0,
) -> FlightPlan:
    """A plan over ``points_m`` (local metres) from the anchor."""
    xs, ys = zip(*points_m, strict=True)
    lon, lat = REGION.to_lonlat(list(xs), list(ys))
    wps = tuple(
        Waypoint(float(a), float(b), k, dwell_s)
        for k, (a, b) in enumerate(zip(lon, lat, strict=True))
    )
    return FlightPlan(
        drone, REGION, alt_m, speed_mps, ANCHOR, wps, Geofence(REGION, ANCHOR, radius_m)
    )
