"""The FastAPI app: the REST and WebSocket API, the tiles, the web UI's files.

:func:`create_app` opens the store (the server owns it, ``docs/api.md``), builds the shared
:class:`~skyquery.server.context.ServerContext`, installs the one error shape, and mounts:

* the API routers (:data:`skyquery.server.api.ROUTERS`) and ``/openapi.json``;
* ``/`` (``static/index.html`` with the first screen's reads inlined), ``/static/...``
  (``static/``) and ``/vendor/leaflet/...`` (the ``xstatic-leaflet`` package's files, so the
  map works offline), from memory (:mod:`skyquery.server.page`).

Example
-------
>>> app = create_app("project.duckdb", token="s3cret-token")     # doctest: +SKIP
>>> uvicorn.run(app, host="127.0.0.1", port=8080)                # doctest: +SKIP
"""

from __future__ import annotations

import json
from pathlib import Path

import xstatic.pkg.leaflet
from fastapi import FastAPI, Request
from fastapi.responses import HTMLResponse, Response

from skyquery import __version__
from skyquery.errors import NotFoundError, ParamError
from skyquery.server.api import ROUTERS
from skyquery.server.auth import check_token
from skyquery.server.context import DEFAULT_MAX_UPLOAD_BYTES, ServerContext, default_data_dir
from skyquery.server.dataframes import Dataframes
from skyquery.server.errors import install_handlers
from skyquery.server.events import EventHub
from skyquery.server.jobs import JobQueue
from skyquery.server.page import StaticCache, first_reads, index_html
from skyquery.server.programs import ProgramStore
from skyquery.server.tiles import TileRenderer
from skyquery.store.catalog import Catalog

#: The web UI's files.
STATIC_DIR = Path(__file__).resolve().parent / "static"


def create_app(
    store_path: str | Path,
    *,
    token: str,
    data_dir: str | Path | None = None,
    max_upload_bytes: int = DEFAULT_MAX_UPLOAD_BYTES,
    hub: EventHub | None = None,
) -> FastAPI:
    """The SkyQuery server over one store.

    Parameters
    ----------
    store_path
        The DuckDB store (created when missing); the server holds it open for writing.
    token
        What ``Authorization: Bearer`` must carry on every mutating route.
    data_dir
        The server's folder (programs, uploads, run outputs); default
        ``<store stem>-server/`` beside the store.
    max_upload_bytes
        The largest upload body accepted (larger ones get 413).
    hub
        The event hub the fleet and the loop publish to (default: a new one, as
        ``app.state.server.hub``).

    The app holds the store open until ``app.state.server.close()``: its own lifespan
    does not close it, since in-process clients (tests, the demo) start and stop an app's
    lifespan many times.
    """
    check_token(token)
    if max_upload_bytes < 1:
        raise ParamError(f"expected max_upload_bytes >= 1, got {max_upload_bytes}")
    store = Path(store_path).resolve()
    folder = Path(data_dir).resolve() if data_dir is not None else default_data_dir(store)
    if folder.exists() and not folder.is_dir():
        raise ParamError(f"expected a folder for the server's data at {folder}, got a file")
    catalog = Catalog.open(store)
    events = hub or EventHub()
    ctx = ServerContext(
        store_path=store,
        catalog=catalog,
        data_dir=folder,
        token=token,
        hub=events,
        jobs=JobQueue(events),
        programs=ProgramStore(folder / "programs"),
        dataframes=Dataframes(folder / "outputs"),
        max_upload_bytes=max_upload_bytes,
    )

    app = FastAPI(
        title="SkyQuery",
        version=__version__,
        description="Programs over drone video, their dataframes on a map, live drones. "
        "See docs/api.md.",
    )
    app.state.server = ctx
    app.state.tiles = TileRenderer(catalog, ctx.cache_dir, lambda: ctx.generation)
    install_handlers(app)
    for router in ROUTERS:
        app.include_router(router)

    static = StaticCache(STATIC_DIR, "no-cache")
    leaflet = StaticCache(Path(xstatic.pkg.leaflet.BASE_DIR), "max-age=86400")

    @app.get("/", include_in_schema=False)
    def index(request: Request) -> HTMLResponse:
        page = STATIC_DIR / "index.html"
        if not page.is_file():
            raise NotFoundError(f"expected the web UI at {page.name}, found none")
        boot = first_reads(request)
        boot["vocabulary"] = json.loads(static.read("dsl_vocabulary.json"))
        html = index_html(page.read_text(encoding="utf-8"), boot)
        return HTMLResponse(html, headers={"Cache-Control": "no-store"})

    @app.get("/static/{path:path}", include_in_schema=False)
    async def static_file(path: str, request: Request) -> Response:
        return static.response(path, request)

    @app.get("/vendor/leaflet/{path:path}", include_in_schema=False)
    async def leaflet_file(path: str, request: Request) -> Response:
        return leaflet.response(path, request)

    return app
