"""``GET /api/health``: the server is up, and what it serves."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from skyquery import __version__
from skyquery.server.api._deps import server

router = APIRouter(tags=["health"])


@router.get("/api/health")
def health(request: Request) -> dict[str, Any]:
    """The version, the store, how many flights and unfinished jobs."""
    ctx = server(request)
    return {
        "ok": True,
        "version": __version__,
        "store": str(ctx.store_path),
        "flights": len(ctx.catalog.list_flights()),
        "jobs_running": ctx.jobs.running(),
    }
