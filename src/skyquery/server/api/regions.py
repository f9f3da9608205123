"""``/api/regions``: the store's regions, their layers and extents."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import Response

from skyquery.errors import NotFoundError
from skyquery.geo.crs import Region
from skyquery.server.api._deps import tiles
from skyquery.server.names import check_name
from skyquery.server.tiles import region_bounds_lonlat

router = APIRouter(tags=["regions"])


def region_json(request: Request, region: Region) -> dict[str, Any]:
    """``Region`` in ``docs/api.md``."""
    layers = [p.stem for p in tiles(request).layer_files(region)]
    return {
        "name": region.name,
        "anchor_lon": region.anchor_lon,
        "anchor_lat": region.anchor_lat,
        "layers": layers,
        "bounds_lonlat": region_bounds_lonlat(tiles(request), region),
    }


@router.get("/api/regions")
def list_regions(request: Request) -> dict[str, Any]:
    """Every region, by name."""
    regions = tiles(request).regions()
    return {"ok": True, "regions": [region_json(request, r) for r in regions]}


@router.get("/api/regions/{name}")
def get_region(name: str, request: Request) -> dict[str, Any]:
    """One region."""
    region = tiles(request).region(check_name(name, "region"))
    return {"ok": True, "region": region_json(request, region)}


@router.get("/api/regions/{name}/layers/{layer}.png", response_class=Response)
def get_layer(name: str, layer: str, request: Request) -> Response:
    """One of the region's layers, the PNG as stored."""
    renderer = tiles(request)
    region = renderer.region(check_name(name, "region"))
    check_name(layer, "layer")
    for png in renderer.layer_files(region):
        if png.stem == layer:
            return Response(png.read_bytes(), media_type="image/png")
    raise NotFoundError(f"expected a layer {layer!r} in region {name!r}, found none")
