"""The browser tests' world: a captured flight in a store, the real server, headless Chromium.

One simulated flight (a few seconds over ``examples/worlds/city_small.json``) is ingested into
a temporary store with ``skyquery simulate`` and ``skyquery ingest``, as a user would; the
server (:func:`skyquery.server.app.create_app`) serves it from uvicorn in a thread on a free
port of 127.0.0.1, and Debian's Chromium drives the page through Playwright. Every page
records its console errors and every request it makes, so a test can assert that nothing
went wrong and nothing left 127.0.0.1.

Set ``SKYQUERY_SCREENSHOTS=DIR`` to save the tests' screenshots under ``DIR``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _ui import (
    CHROMIUM,
    CHROMIUM_ARGS,
    WAIT_S,
    LiveServer,
    Ui,
    capture_flight,
    on_uvicorn,
    serve,
)

#: The browser's loop: one drone, two rounds of a 30 s route, no hover, video off, 12x.
LOOP = {"drones": 1, "rounds": 2, "speedup": 12.0, "max_route_s": 30.0, "dwell_s": 0.0}


@pytest.fixture(scope="session")
def chromium_path() -> Path:
    """Debian's Chromium; the browser tests skip when it is not installed."""
    if not CHROMIUM.is_file():
        pytest.skip(f"the browser tests need Debian's chromium at {CHROMIUM}; it is absent")
    return CHROMIUM


@pytest.fixture(scope="session")
def captured(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A store holding one small simulated flight: ``{"store", "flight_dir"}``."""
    store, flight_dir = capture_flight(tmp_path_factory.mktemp("captured"))
    return {"store": store, "flight_dir": flight_dir}


@pytest.fixture(scope="session")
def server(
    chromium_path: Path, captured: dict[str, Path], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[LiveServer]:
    """The real app on uvicorn in a thread on a free port of 127.0.0.1, over a store copy."""
    d = tmp_path_factory.mktemp("served")
    store = d / "project.duckdb"
    shutil.copy(captured["store"], store)
    with serve(store, captured["flight_dir"]) as live:
        yield live


@pytest.fixture(scope="session")
def browser(chromium_path: Path) -> Iterator[Any]:
    """Headless Chromium (Debian's), shared by the session's pages."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(chromium_path), args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="module")
def loop_server(
    chromium_path: Path, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[tuple[LiveServer, Any]]:
    """The real app on uvicorn with the closed loop hosted behind it (:data:`LOOP`), the
    city shown but the loop not started: ``(server, host)``; the test calls
    ``host.start()``."""
    import secrets

    from skyquery.pipeline.loop import LoopParams
    from skyquery.server.app import create_app
    from skyquery.server.loop_host import LoopHost, LoopHostParams

    d = tmp_path_factory.mktemp("looped-ui")
    token = secrets.token_hex(16)
    app = create_app(d / "s.duckdb", token=token)
    ctx = app.state.server
    host = LoopHost(ctx, app.state.tiles, d / "s.duckdb", d / "loop", LoopParams(**LOOP),
                    host=LoopHostParams(position_hz=5.0))  # fmt: skip
    host.prepare()
    try:
        with on_uvicorn(app) as url:
            live = LiveServer(url=url, token=token, hub=ctx.hub, store=d / "s.duckdb",
                              flight_id="", flight_dir=d / "loop")  # fmt: skip
            yield live, host
    finally:
        host.stop(timeout_s=120.0)
        ctx.close()


@contextlib.contextmanager
def _page(browser: Any, server: LiveServer) -> Iterator[Ui]:
    """A fresh browser context and page on ``server``, recording errors and requests."""
    context = browser.new_context(viewport={"width": 1440, "height": 900})
    page = context.new_page()
    page.set_default_timeout(WAIT_S * 1000)
    shots = os.environ.get("SKYQUERY_SCREENSHOTS")
    u = Ui(page=page, server=server, shots=Path(shots) if shots else None)
    page.on("console", lambda m: u.console_errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: u.console_errors.append(f"uncaught: {e}"))
    page.on("request", lambda r: u.requests.append(r.url))
    try:
        yield u
    finally:
        context.close()


@pytest.fixture()
def ui(browser: Any, server: LiveServer) -> Iterator[Ui]:
    """A fresh browser context and page on the server, recording errors and requests."""
    with _page(browser, server) as u:
        yield u


@pytest.fixture()
def loop_ui(browser: Any, loop_server: tuple[LiveServer, Any]) -> Iterator[tuple[Ui, Any]]:
    """A fresh page on the server with the loop behind it: ``(ui, loop host)``."""
    with _page(browser, loop_server[0]) as u:
        yield u, loop_server[1]
