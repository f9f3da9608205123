"""The route file: one drone's flight, self-contained (what ``skyquery fly`` flies).

``skyquery route --problem P --anchor LON,LAT --alt 60 --routes-out DIR`` writes one per
drone; ``skyquery fly --route FILE`` and ``skyquery fleet --routes DIR`` read them. The
file alone says where to fly: the region anchor, the altitude, and every waypoint in lon/lat
(with its local metres and the router's cell id beside it)::

    {
      "format": "skyquery-route/1",                       required, this exact string
      "drone": "pad-1",                                   required
      "region": {"name": "demo", "lon": -83.5, "lat": 41.6},  required (the local frame)
      "alt_m": 60.0,                                      required, survey height above home
      "speed_mps": 10.0,                                  optional, default 10
      "depot": {"lon": -83.5, "lat": 41.6},               optional, default the anchor
      "waypoints": [                                      required, at least one
        {"lon": -83.4994, "lat": 41.5993, "cell": 100,    lon/lat required
         "x_m": 50.0, "y_m": -75.0, "dwell_s": 20.0}      optional; x_m/y_m must match lon/lat
      ],
      "geofence": {"radius_m": 1000.0, "max_alt_m": 120.0,        optional
                   "polygon": [[lon, lat], ...]}
    }

Unknown keys are an error, as in the routing problem's format, so that a misspelt key never
silently falls back to a default.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from skyquery.errors import SkyQueryError
from skyquery.fleet.geofence import Geofence
from skyquery.geo.crs import Region

FORMAT = "skyquery-route/1"
_KEYS = {"format", "drone", "region", "alt_m", "speed_mps", "depot", "waypoints", "geofence"}
_WP_KEYS = {"lon", "lat", "cell", "x_m", "y_m", "dwell_s"}
#: x_m/y_m beside lon/lat must agree to this (metres), or the file contradicts itself.
XY_TOLERANCE_M = 1.0


class RouteFileError(SkyQueryError, ValueError):
    """A route file is missing, not JSON, or does not follow the route format."""


@dataclass(frozen=True)
class Waypoint:
    """One survey point: WGS84 degrees, the router's cell id (or -1), hover time."""

    lon: float
    lat: float
    cell: int = -1
    dwell_s: float = 0.0


@dataclass(frozen=True)
class FlightPlan:
    """A route file, read and checked (see the module docstring)."""

    drone: str
    region: Region
    alt_m: float
    speed_mps: float
    depot_lonlat: tuple[float, float]
    waypoints: tuple[Waypoint, ...]
    geofence: Geofence
    source: str = ""

    def waypoints_m(self) -> np.ndarray:
        """The waypoints in the region frame, ``(n, 2)`` metres."""
        lon = [w.lon for w in self.waypoints]
        lat = [w.lat for w in self.waypoints]
        x, y = self.region.to_local(lon, lat)
        return np.column_stack([x, y])

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (what :func:`write_route_file` writes)."""
        xy = self.waypoints_m()
        return {
            "format": FORMAT,
            "drone": self.drone,
            "region": self.region.to_dict(),
            "alt_m": self.alt_m,
            "speed_mps": self.speed_mps,
            "depot": {"lon": self.depot_lonlat[0], "lat": self.depot_lonlat[1]},
            "waypoints": [
                {
                    "lon": w.lon,
                    "lat": w.lat,
                    "cell": w.cell,
                    "x_m": round(float(xy[k, 0]), 3),
                    "y_m": round(float(xy[k, 1]), 3),
                    "dwell_s": w.dwell_s,
                }
                for k, w in enumerate(self.waypoints)
            ],
            "geofence": self.geofence.to_dict(),
        }


def read_route_file(path: str | Path) -> FlightPlan:
    """Read and check a route file; :class:`RouteFileError` says what is wrong and where."""
    p = Path(path)
    if p.is_dir():
        raise RouteFileError(f"expected a route file, got the folder {p}")
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError as e:
        raise RouteFileError(f"route file {p} does not exist") from e
    except (OSError, UnicodeDecodeError) as e:
        raise RouteFileError(f"cannot read route file {p}: {e}") from e
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise RouteFileError(f"{p}:{e.lineno}:{e.colno}: route file is not JSON: {e.msg}") from e
    return plan_from_dict(d, str(p))


def plan_from_dict(d: Any, source: str = "route") -> FlightPlan:
    """Check a parsed route file (see the module docstring)."""
    if not isinstance(d, dict):
        raise RouteFileError(f"{source}: expected a JSON object, got {type(d).__name__}")
    unknown = sorted(set(d) - _KEYS)
    if unknown:
        raise RouteFileError(f"{source}: unknown keys {unknown} (expected among {sorted(_KEYS)})")
    missing = sorted({"format", "drone", "region", "alt_m", "waypoints"} - set(d))
    if missing:
        raise RouteFileError(f"{source}: missing keys {missing}")
    if d["format"] != FORMAT:
        raise RouteFileError(f"{source}: expected format {FORMAT!r}, got {d['format']!r}")
    if not isinstance(d["drone"], str) or not d["drone"]:
        raise RouteFileError(f"{source}: expected 'drone' as a non-empty name, got {d['drone']!r}")
    reg = d["region"]
    if not isinstance(reg, dict):
        raise RouteFileError(f"{source}: expected 'region' as {{lon, lat}}, got {reg!r}")
    try:
        region = Region.from_dict(reg)
    except SkyQueryError as e:
        raise RouteFileError(f"{source}: region: {e}") from e
    alt = _number(d["alt_m"], "alt_m", source, 2.0, 500.0)
    speed = _number(d.get("speed_mps", 10.0), "speed_mps", source, 0.5, 30.0)
    depot_d = d.get("depot", {"lon": region.anchor_lon, "lat": region.anchor_lat})
    depot = _lonlat(depot_d, f"{source}: depot")
    wps_d = d["waypoints"]
    if not isinstance(wps_d, list) or not wps_d:
        raise RouteFileError(f"{source}: expected a non-empty 'waypoints' list, got {wps_d!r}")
    wps = []
    for k, w in enumerate(wps_d):
        where = f"{source}: waypoint {k}"
        if not isinstance(w, dict):
            raise RouteFileError(f"{where}: expected an object with lon and lat, got {w!r}")
        bad = sorted(set(w) - _WP_KEYS)
        if bad:
            raise RouteFileError(f"{where}: unknown keys {bad} (expected among {sorted(_WP_KEYS)})")
        lon, lat = _lonlat(w, where)
        if "x_m" in w or "y_m" in w:
            x, y = region.to_local([lon], [lat])
            xm = _number(w.get("x_m", x[0]), "x_m", where, -1e6, 1e6)
            ym = _number(w.get("y_m", y[0]), "y_m", where, -1e6, 1e6)
            off = math.hypot(xm - float(x[0]), ym - float(y[0]))
            if off > XY_TOLERANCE_M:
                raise RouteFileError(
                    f"{where}: x_m/y_m ({xm:.1f}, {ym:.1f}) are {off:.1f} m from its lon/lat "
                    f"(expected within {XY_TOLERANCE_M:g} m in the region frame)"
                )
        cell = w.get("cell", -1)
        if not isinstance(cell, int) or isinstance(cell, bool):
            raise RouteFileError(f"{where}: expected an integer 'cell', got {cell!r}")
        dwell = _number(w.get("dwell_s", 0.0), "dwell_s", where, 0.0, 3600.0)
        wps.append(Waypoint(lon, lat, cell, dwell))
    fence_d = d.get("geofence", {})
    try:
        fence = Geofence.from_dict(fence_d, region, depot)
    except SkyQueryError as e:
        raise RouteFileError(f"{source}: geofence: {e}") from e
    return FlightPlan(d["drone"], region, alt, speed, depot, tuple(wps), fence, source)


def plan_from_cells(
    drone: str,
    region: Region,
    alt_m: float,
    speed_mps: float,
    depot_xy_m: tuple[float, float],
    cells_xy_m: Sequence[tuple[float, float]],
    cell_ids: Sequence[int],
    dwell_s: Sequence[float],
) -> FlightPlan:
    """A flight plan from a router's route: its cells (local metres) become lon/lat
    waypoints at ``alt_m``; the fence is the default cylinder around the depot."""
    if not cells_xy_m:
        raise RouteFileError(f"drone {drone!r} has no cells to visit")
    xs, ys = zip(*cells_xy_m, strict=True)
    lon, lat = region.to_lonlat(list(xs), list(ys))
    dlon, dlat = region.to_lonlat([depot_xy_m[0]], [depot_xy_m[1]])
    depot = (float(dlon[0]), float(dlat[0]))
    wps = tuple(
        Waypoint(float(lon[k]), float(lat[k]), int(cell_ids[k]), float(dwell_s[k]))
        for k in range(len(xs))
    )
    d = {"lon": depot[0], "lat": depot[1]}
    plan = FlightPlan(
        drone, region, alt_m, speed_mps, depot, wps, Geofence.from_dict({}, region, depot)
    )
    return plan_from_dict(plan.to_dict() | {"depot": d}, f"route of {drone}")


def write_route_file(plan: FlightPlan, path: str | Path) -> Path:
    """Write ``plan`` as a route file; returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(plan.to_dict(), indent=1) + "\n", encoding="utf-8")
    return p


def parse_lonlat(text: str, option: str) -> tuple[float, float]:
    """``"LON,LAT"`` (WGS84 degrees) as a pair; :class:`RouteFileError` names the option."""
    parts = text.split(",")
    try:
        lon, lat = (float(x) for x in parts)
    except ValueError:
        raise RouteFileError(f"expected {option} as LON,LAT in degrees, got {text!r}") from None
    if not (
        math.isfinite(lon) and -180.0 <= lon <= 180.0 and math.isfinite(lat) and -90.0 < lat < 90.0
    ):
        raise RouteFileError(
            f"expected {option} with lon in [-180, 180] and lat in (-90, 90), got {text!r}"
        )
    return lon, lat


def _number(v: Any, name: str, where: str, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise RouteFileError(f"{where}: expected {name} as a finite number, got {v!r}")
    if not (lo <= v <= hi):
        raise RouteFileError(f"{where}: expected {name} in [{lo:g}, {hi:g}], got {v!r}")
    return float(v)


def _lonlat(d: Any, where: str) -> tuple[float, float]:
    if not isinstance(d, dict) or "lon" not in d or "lat" not in d:
        raise RouteFileError(f"{where}: expected 'lon' and 'lat', got {d!r}")
    return (
        _number(d["lon"], "lon", where, -180.0, 180.0),
        _number(d["lat"], "lat", where, -90.0, 90.0),
    )
