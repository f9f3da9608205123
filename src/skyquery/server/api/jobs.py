"""``/api/jobs``: the jobs' progress, and cancelling one."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from skyquery.server.api._deps import AUTH, server
from skyquery.server.names import check_name

router = APIRouter(tags=["jobs"])


@router.get("/api/jobs")
def list_jobs(request: Request) -> dict[str, Any]:
    """Every job, newest first."""
    return {"ok": True, "jobs": [j.to_json() for j in server(request).jobs.list()]}


@router.get("/api/jobs/{job_id}")
def get_job(job_id: str, request: Request) -> dict[str, Any]:
    """One job."""
    return {"ok": True, "job": server(request).jobs.get(check_name(job_id, "job")).to_json()}


@router.post("/api/jobs/{job_id}/cancel", dependencies=AUTH)
def cancel_job(job_id: str, request: Request) -> dict[str, Any]:
    """Cancel a queued job now, or a running one before its next flight."""
    return {"ok": True, "job": server(request).jobs.cancel(check_name(job_id, "job")).to_json()}
