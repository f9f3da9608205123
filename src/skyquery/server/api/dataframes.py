"""``/api/dataframes`` and ``/api/priorities``: the runs' outputs, by page, as GeoJSON, CSV."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Query, Request
from fastapi.responses import FileResponse, JSONResponse

from skyquery.server.api._deps import server
from skyquery.server.dataframes import MAX_PAGE_ROWS
from skyquery.server.names import check_name

router = APIRouter(tags=["dataframes"])

_T0 = Query(None, description="Only rows at or after this Unix time.", allow_inf_nan=False)
_T1 = Query(None, description="Only rows at or before this Unix time.", allow_inf_nan=False)


@router.get("/api/dataframes")
def list_dataframes(request: Request) -> dict[str, Any]:
    """Every dataframe of every program's latest run."""
    return {"ok": True, "dataframes": server(request).dataframes.list_all()}


@router.get("/api/dataframes/{program}/{name}")
def get_dataframe(program: str, name: str, request: Request) -> dict[str, Any]:
    """One dataframe's type, size, columns and time range."""
    return {"ok": True, "dataframe": server(request).dataframes.describe(program, name)}


@router.get("/api/dataframes/{program}/{name}/rows")
def rows(
    program: str,
    name: str,
    request: Request,
    offset: int = Query(0, ge=0, le=2**62),
    limit: int = Query(100, ge=1, le=MAX_PAGE_ROWS),
    t0: float | None = _T0,
    t1: float | None = _T1,
    columns: str | None = Query(
        None, description="Comma-separated columns (default: all but binary and list ones)."
    ),
) -> JSONResponse:
    """One page of rows, as the run's Parquet file holds them."""
    cols = None if columns is None else [c.strip() for c in columns.split(",") if c.strip()]
    # Already JSON-ready: skip FastAPI's per-value encoder (a page is the hot read).
    return JSONResponse(server(request).dataframes.rows(program, name, offset, limit, t0, t1, cols))


@router.get("/api/dataframes/{program}/{name}/geojson")
def geojson(
    program: str, name: str, request: Request, t0: float | None = _T0, t1: float | None = _T1
) -> JSONResponse:
    """The run's GeoJSON (WGS84) of the dataframe."""
    return JSONResponse(server(request).dataframes.geojson(program, name, t0, t1))


@router.get("/api/dataframes/{program}/{name}/csv", response_class=FileResponse)
def csv(program: str, name: str, request: Request) -> FileResponse:
    """The run's CSV of the dataframe, as a download."""
    path = server(request).dataframes.file(program, name, ".csv")
    return FileResponse(path, media_type="text/csv", filename=f"{program}-{name}.csv")


@router.get("/api/dataframes/{program}/{name}/times")
def times(program: str, name: str, request: Request) -> dict[str, Any]:
    """The distinct times of the rows, for a time slider."""
    return server(request).dataframes.times(program, name)


@router.get("/api/priorities")
def priorities(request: Request) -> dict[str, Any]:
    """Every priority matrix (``Aggregate(..., Priority)``) with its cells at the latest time."""
    dfs = server(request).dataframes
    out = []
    for prog in dfs.programs():
        for name, e in dfs.index(prog)["dataframes"].items():
            if not e.get("priority"):
                continue
            check_name(name, "dataframe")
            tbl = dfs.table(prog, name)
            cols = [c for c in ("i", "j", "cell_id", "value") if c in tbl.column_names]
            out.append({"program": prog, "dataframe": name, "rows": tbl.num_rows,
                        "cells": tbl.select(cols).to_pylist(),
                        "geojson_url": f"/api/dataframes/{prog}/{name}/geojson"})  # fmt: skip
    return {"ok": True, "priorities": out}
