"""``/tiles/{z}/{x}/{y}.png``: basemap and orthomosaic tiles (:mod:`skyquery.server.tiles`)."""

from __future__ import annotations

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from skyquery.server.api._deps import tiles
from skyquery.server.names import check_name
from skyquery.server.tiles import parse_layers

router = APIRouter(tags=["tiles"])


@router.get("/tiles/{z}/{x}/{y}.png", response_class=Response)
def tile(
    z: int,
    x: int,
    y: int,
    request: Request,
    layers: str | None = Query(None, description="basemap, ortho or both (default)."),
    region: str | None = Query(None, description="One region (default: all)."),
) -> Response:
    """A 256x256 RGBA PNG of the region rasters and the aligned flights."""
    names = parse_layers(layers)
    reg = None if region is None else check_name(region, "region")
    png = tiles(request).render(z, x, y, names, reg)
    return Response(png, media_type="image/png", headers={"Cache-Control": "max-age=60"})
