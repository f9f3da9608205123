"""``/api/programs`` and ``/api/check``: saved programs, checking a source, running one."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field

from skyquery.server.api._deps import AUTH, server
from skyquery.server.cache import LRUCache
from skyquery.server.names import check_name
from skyquery.server.programs import MAX_SOURCE_CHARS, check_source, program_json
from skyquery.server.runs import run_work

router = APIRouter(tags=["programs"])


class ProgramIn(BaseModel):
    """A program to save."""

    name: str = Field(..., min_length=1, max_length=128, description="A safe name: [A-Za-z0-9_.-]")
    source: str = Field(..., max_length=MAX_SOURCE_CHARS, description="The DSL source.")


class CheckIn(BaseModel):
    """A source to check."""

    source: str = Field(..., max_length=MAX_SOURCE_CHARS)
    name: str = Field("draft", min_length=1, max_length=128)
    models: dict[str, str] = Field(
        default_factory=dict, description="Model aliases, e.g. car_model -> groundtruth."
    )


class RunIn(BaseModel):
    """How to run a program."""

    models: dict[str, str] = Field(default_factory=dict)
    cell_m: float = Field(5.0, ge=0.1, le=10_000.0, description="The default grid cell, metres.")


#: Checks by what decides them: a page load lists every saved program with its check, and
#: the same source checks the same until the store's models or the programs folder change.
_checks = LRUCache(256)


def _check(request: Request, source: str, name: str, models: dict[str, str]) -> dict[str, Any]:
    ctx = server(request)
    return check_source(ctx.catalog, source, name, models, ctx.model_names())


def _saved_check(request: Request, source: str, name: str) -> dict[str, Any]:
    """A saved program's check, cached (``POST /api/check``, as the user types, is not)."""
    ctx = server(request)
    models: dict[str, str] = {}
    known = ctx.model_names()
    folder = ctx.programs.folder
    stamp = folder.stat().st_mtime_ns if folder.is_dir() else 0
    key = (str(ctx.store_path), name, source, tuple(sorted(models.items())), tuple(known), stamp)
    return _checks.get(key, lambda: check_source(ctx.catalog, source, name, models, known))


@router.get("/api/programs")
def list_programs(request: Request) -> dict[str, Any]:
    """Every saved program, by name, with its check."""
    ctx = server(request)
    return {"ok": True, "programs": [program_json(p, _saved_check(request, p.source, p.name))
                                     for p in ctx.programs.list()]}  # fmt: skip


@router.get("/api/programs/{name}")
def get_program(name: str, request: Request) -> dict[str, Any]:
    """One saved program."""
    p = server(request).programs.get(name)
    return {"ok": True, "program": program_json(p, _saved_check(request, p.source, p.name))}


@router.post("/api/programs", dependencies=AUTH, status_code=201)
def save_program(body: ProgramIn, request: Request) -> JSONResponse:
    """Create a program, or replace the one of that name (201 new, 200 replaced)."""
    check_name(body.name, "program")
    p, created = server(request).programs.save(body.name, body.source)
    out = {"ok": True, "program": program_json(p, _check(request, p.source, p.name, {}))}
    return JSONResponse(out, status_code=201 if created else 200)


@router.delete("/api/programs/{name}", dependencies=AUTH)
def delete_program(name: str, request: Request) -> dict[str, Any]:
    """Remove a saved program (its last run's dataframes stay)."""
    server(request).programs.delete(name)
    return {"ok": True, "deleted": name}


@router.post("/api/check")
def check(body: CheckIn, request: Request) -> dict[str, Any]:
    """Check a source as ``skyquery check --store`` does: errors with line and col."""
    check_name(body.name, "program")
    return _check(request, body.source, body.name, body.models)


@router.post("/api/programs/check", include_in_schema=False)
def check_alias(body: CheckIn, request: Request) -> dict[str, Any]:
    """``/api/check`` under the programs' prefix."""
    return check(body, request)


@router.post("/api/programs/{name}/run", dependencies=AUTH, status_code=202)
def run(name: str, request: Request, body: RunIn | None = None) -> JSONResponse:
    """Run a saved program on the captured flights, as a job."""
    ctx = server(request)
    params = body or RunIn(models={}, cell_m=5.0)
    work = run_work(ctx, name, params.models, params.cell_m)
    job = ctx.jobs.submit("run", name, work)
    return JSONResponse({"ok": True, "job": job.to_json()}, status_code=202)
