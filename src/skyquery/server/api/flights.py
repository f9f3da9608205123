"""``/api/flights``: the captured flights, their thumbnails, tracks and footprints; uploads."""

from __future__ import annotations

import io
from typing import Any

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response
from PIL import Image

from skyquery.errors import NotFoundError, SkyQueryError
from skyquery.flight.video import open_frames
from skyquery.server.api._deps import AUTH, server
from skyquery.server.cache import LRUCache
from skyquery.server.context import ServerContext
from skyquery.server.names import check_name
from skyquery.server.uploads import FILE_FIELDS, TEXT_FIELDS, ingest_form, receive_form
from skyquery.store.catalog import FlightRecord
from skyquery.store.export import frames_rows, telemetry_track_rows
from skyquery.store.queries import frame_footprints

router = APIRouter(tags=["flights"])

#: The widest thumbnail, pixels.
THUMBNAIL_MAX_PX = 320
_thumbnails = LRUCache(256)

_UPLOAD_SCHEMA = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "properties": {
                        **{f: {"type": "string", "format": "binary"} for f in FILE_FIELDS},
                        **{f: {"type": "string"} for f in TEXT_FIELDS},
                    },
                }
            }
        },
    }
}


def flight_json(ctx: ServerContext, rec: FlightRecord) -> dict[str, Any]:
    """``Flight`` in ``docs/api.md``."""
    base = f"/api/flights/{rec.id}"
    return {
        "id": rec.id, "drone": rec.drone, "region": rec.region, "start_t": rec.start_t,
        "duration_s": rec.duration_s, "frame_count": rec.frame_count, "fps": rec.fps,
        "width_px": rec.width_px, "height_px": rec.height_px, "media_kind": rec.media_kind,
        "aligned_frames": frame_footprints(ctx.catalog, rec.id).num_rows,
        "thumbnail_url": f"{base}/thumbnail.png", "track_url": f"{base}/track.geojson",
        "footprints_url": f"{base}/footprints.geojson",
    }  # fmt: skip


def _record(ctx: ServerContext, flight_id: str) -> FlightRecord:
    return ctx.catalog.get_flight_record(check_name(flight_id, "flight"))


@router.get("/api/flights")
def list_flights(request: Request) -> dict[str, Any]:
    """Every complete flight, by start time."""
    ctx = server(request)
    stored = [flight_json(ctx, r) for r in ctx.catalog.list_flights()]
    ids = {f["id"] for f in stored}
    extra = [f for f in ctx.flight_dirs.list() if f["id"] not in ids]
    flights = sorted(stored + extra, key=lambda f: (f["start_t"], f["id"]))
    return {"ok": True, "flights": flights}


@router.get("/api/flights/{flight_id}")
def get_flight(flight_id: str, request: Request) -> dict[str, Any]:
    """One flight."""
    ctx = server(request)
    if _from_dir(ctx, flight_id):
        return {"ok": True, "flight": ctx.flight_dirs.get(flight_id).json}
    return {"ok": True, "flight": flight_json(ctx, _record(ctx, flight_id))}


def _from_dir(ctx: ServerContext, flight_id: str) -> bool:
    """Whether the flight is shown from its directory (not in the store)."""
    check_name(flight_id, "flight")
    return flight_id in ctx.flight_dirs and not ctx.catalog.has_flight(flight_id)


def _thumbnail(rec: FlightRecord) -> bytes:
    if not rec.media_path:
        raise NotFoundError(f"expected a video for flight {rec.id!r}, found none")
    try:
        with open_frames(rec.media_path, rec.fps) as src:
            n = src.info.frame_count
            rgb = src.read(max(n // 2, 0)).image[..., ::-1]
    except SkyQueryError as e:
        raise NotFoundError(
            f"expected the video of flight {rec.id!r} to be readable, got: {e}"
        ) from None
    im = Image.fromarray(rgb.copy(), "RGB")
    if im.width > THUMBNAIL_MAX_PX:
        im = im.resize((THUMBNAIL_MAX_PX, max(1, round(im.height * THUMBNAIL_MAX_PX / im.width))))
    buf = io.BytesIO()
    im.save(buf, format="PNG")
    return buf.getvalue()


@router.get("/api/flights/{flight_id}/thumbnail.png", response_class=Response)
def thumbnail(flight_id: str, request: Request) -> Response:
    """The middle frame of the flight's video, at most 320 px wide."""
    ctx = server(request)
    if _from_dir(ctx, flight_id):
        raise NotFoundError(f"expected a video for flight {flight_id!r}, found none")
    rec = _record(ctx, flight_id)
    png = _thumbnails.get((rec.id, rec.content_hash), lambda: _thumbnail(rec))
    return Response(png, media_type="image/png", headers={"Cache-Control": "max-age=3600"})


@router.get("/api/flights/{flight_id}/track.geojson")
def track(flight_id: str, request: Request) -> dict[str, Any]:
    """The telemetry track as one LineString (lon/lat)."""
    ctx = server(request)
    if _from_dir(ctx, flight_id):
        return ctx.flight_dirs.get(flight_id).track
    rec = _record(ctx, flight_id)
    return telemetry_track_rows(ctx.catalog, rec.id).to_geojson()


@router.get("/api/flights/{flight_id}/footprints.geojson")
def footprints(flight_id: str, request: Request) -> dict[str, Any]:
    """The aligned frames' footprints (lon/lat Polygons)."""
    ctx = server(request)
    if _from_dir(ctx, flight_id):
        return ctx.flight_dirs.get(flight_id).footprints
    rec = _record(ctx, flight_id)
    return frames_rows(ctx.catalog, rec.id).to_geojson()


@router.post("/api/flights", dependencies=AUTH, status_code=201, openapi_extra=_UPLOAD_SCHEMA)
async def upload_flight(request: Request) -> JSONResponse:
    """Upload a flight (a tar of a flight directory, or video + telemetry) and ingest it."""
    ctx = server(request)
    form = await receive_form(
        request.headers.get("content-type"),
        request.headers.get("content-length"),
        request.stream(),
        ctx.uploads_dir,
        ctx.max_upload_bytes,
    )
    result, warnings = await run_in_threadpool(
        ingest_form, ctx.catalog, form, ctx.uploads_dir, ctx.max_upload_bytes
    )
    ctx.bump()
    rec = ctx.catalog.get_flight_record(result.flight_id)
    body = {
        "ok": True,
        "status": result.status,
        "flight": flight_json(ctx, rec),
        "warnings": warnings,
    }
    return JSONResponse(body, status_code=201)
