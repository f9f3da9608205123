"""``/api/drones``: each drone's latest state, planned route and mission log (from the hub)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from skyquery.errors import NotFoundError
from skyquery.server.api._deps import server
from skyquery.server.events import DroneState
from skyquery.server.names import check_name

router = APIRouter(tags=["drones"])


def _drone(request: Request, drone_id: str) -> DroneState:
    d = server(request).hub.drone(check_name(drone_id, "drone"))
    if d is None:
        raise NotFoundError(f"expected a drone {drone_id!r}, found none")
    return d


@router.get("/api/drones")
def list_drones(request: Request) -> dict[str, Any]:
    """Every drone's latest state, by id."""
    return {"ok": True, "drones": [d.to_json() for d in server(request).hub.drones()]}


@router.get("/api/drones/{drone_id}")
def get_drone(drone_id: str, request: Request) -> dict[str, Any]:
    """One drone's latest state."""
    return {"ok": True, "drone": _drone(request, drone_id).to_json()}


@router.get("/api/drones/{drone_id}/route")
def route(drone_id: str, request: Request) -> dict[str, Any]:
    """The drone's planned route as a GeoJSON LineString (no feature when it has none)."""
    d = _drone(request, drone_id)
    feats = []
    if len(d.route_lonlat) >= 2:
        line = {"type": "LineString", "coordinates": [list(p) for p in d.route_lonlat]}
        feats.append(
            {"type": "Feature", "properties": {"drone": d.id, "state": d.state}, "geometry": line}
        )
    return {"type": "FeatureCollection", "features": feats}


@router.get("/api/drones/{drone_id}/log")
def log(drone_id: str, request: Request) -> dict[str, Any]:
    """The drone's mission log, oldest first."""
    d = _drone(request, drone_id)
    return {"ok": True, "drone": d.id, "log": server(request).hub.drone_log(d.id)}
