"""The geofence a mission is checked against before it is uploaded.

A fence is a cylinder around the depot (ArduPilot's FENCE_RADIUS and FENCE_ALT_MAX) and,
optionally, an inclusion polygon in lon/lat (a FENCE_POLYGON). A mission with a waypoint
outside it is refused before anything is sent to the vehicle, with the waypoint named. The
default ceiling, 120 m, is the EU and US limit for open-category drone flight.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from shapely.geometry import Point, Polygon

from skyquery.errors import SkyQueryError
from skyquery.geo.crs import Region

DEFAULT_RADIUS_M = 1000.0
DEFAULT_MAX_ALT_M = 120.0


class GeofenceError(SkyQueryError, ValueError):
    """A waypoint lies outside the geofence, or the fence itself is malformed."""


@dataclass(frozen=True)
class Geofence:
    """A cylinder around ``center_lonlat`` plus an optional inclusion polygon.

    Parameters
    ----------
    region : Region
        The local frame distances are measured in.
    center_lonlat : tuple of float
        The cylinder's centre (the depot).
    radius_m, max_alt_m : float
        Horizontal radius and ceiling (above home).
    polygon_lonlat : sequence of (lon, lat) or None
        An inclusion polygon (at least 3 corners).
    """

    region: Region
    center_lonlat: tuple[float, float]
    radius_m: float = DEFAULT_RADIUS_M
    max_alt_m: float = DEFAULT_MAX_ALT_M
    polygon_lonlat: tuple[tuple[float, float], ...] | None = None

    def __post_init__(self) -> None:
        for name in ("radius_m", "max_alt_m"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not (math.isfinite(v) and v > 0)
            ):
                raise GeofenceError(f"expected {name} > 0, got {v!r}")
        if self.polygon_lonlat is not None and len(self.polygon_lonlat) < 3:
            raise GeofenceError(
                f"expected a fence polygon of at least 3 corners, got {len(self.polygon_lonlat)}"
            )

    def _polygon_m(self) -> Polygon | None:
        if self.polygon_lonlat is None:
            return None
        lon, lat = zip(*self.polygon_lonlat, strict=True)
        x, y = self.region.to_local(lon, lat)
        poly = Polygon(np.column_stack([x, y]))
        if not poly.is_valid:
            raise GeofenceError("the fence polygon crosses itself")
        return poly

    def violations(self, points_lonlat: Sequence[tuple[float, float]], alt_m: float) -> list[str]:
        """One line per point outside the fence (empty when all are inside)."""
        out: list[str] = []
        if alt_m > self.max_alt_m:
            out.append(f"altitude {alt_m:g} m is above the fence ceiling {self.max_alt_m:g} m")
        if not points_lonlat:
            return out
        lon, lat = zip(*points_lonlat, strict=True)
        x, y = self.region.to_local(lon, lat)
        cx, cy = self.region.to_local([self.center_lonlat[0]], [self.center_lonlat[1]])
        poly = self._polygon_m()
        for k in range(len(x)):
            d = math.hypot(float(x[k] - cx[0]), float(y[k] - cy[0]))
            where = f"waypoint {k} at ({lon[k]:.6f}, {lat[k]:.6f})"
            if d > self.radius_m:
                out.append(
                    f"{where} is {d:.0f} m from the depot, beyond the fence radius "
                    f"{self.radius_m:g} m"
                )
            elif poly is not None and not poly.covers(Point(float(x[k]), float(y[k]))):
                out.append(f"{where} is outside the fence polygon")
        return out

    def check(self, points_lonlat: Sequence[tuple[float, float]], alt_m: float) -> None:
        """Raise :class:`GeofenceError` naming the first violation (and how many there are)."""
        bad = self.violations(points_lonlat, alt_m)
        if bad:
            more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
            raise GeofenceError(f"mission rejected before upload: {bad[0]}{more}")

    def to_dict(self) -> dict[str, Any]:
        """The route file's ``geofence`` object."""
        d: dict[str, Any] = {"radius_m": self.radius_m, "max_alt_m": self.max_alt_m}
        if self.polygon_lonlat is not None:
            d["polygon"] = [list(p) for p in self.polygon_lonlat]
        return d

    @classmethod
    def from_dict(cls, d: Any, region: Region, center_lonlat: tuple[float, float]) -> Geofence:
        """Read the route file's ``geofence`` object (every key optional)."""
        if not isinstance(d, dict):
            raise GeofenceError(f"expected an object, got {d!r}")
        bad = sorted(set(d) - {"radius_m", "max_alt_m", "polygon"})
        if bad:
            raise GeofenceError(f"unknown keys {bad} (expected radius_m, max_alt_m, polygon)")
        poly = d.get("polygon")
        corners = None
        if poly is not None:
            try:
                corners = tuple((float(p[0]), float(p[1])) for p in poly)
            except (TypeError, ValueError, IndexError) as e:
                raise GeofenceError(f"expected polygon as [[lon, lat], ...], got {poly!r}") from e
        return cls(
            region,
            center_lonlat,
            d.get("radius_m", DEFAULT_RADIUS_M),
            d.get("max_alt_m", DEFAULT_MAX_ALT_M),
            corners,
        )
