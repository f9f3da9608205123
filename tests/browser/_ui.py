"""What the browser tests share: Chromium's flags, the live server, a page that records.

Imported by ``conftest.py`` (which puts this folder on ``sys.path``) and by the tests.
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
import secrets
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

ROOT = Path(__file__).resolve().parents[2]
WORLD = ROOT / "examples" / "worlds" / "city_small.json"
ROUTE = ROOT / "examples" / "worlds" / "routes" / "survey_200m.json"
CHROMIUM = Path("/usr/bin/chromium")
#: Chromium's flags: headless, and none of its own calls home (updates, sync, QUIC probes).
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
#: The captured flight's id.
FLIGHT_ID = "ui-f1"
#: The seconds a page element may take to appear before a test fails.
WAIT_S = 15.0


def ws_library() -> str | None:
    """The WebSocket library uvicorn would use (``websockets`` or ``wsproto``), or None.

    Without one, uvicorn answers the page's ``/ws`` upgrade with 404: the browser logs that
    failed handshake as a console error and the UI falls back to polling the REST routes.
    """
    for name in ("websockets", "wsproto"):
        if importlib.util.find_spec(name) is not None:
            return name
    return None


@dataclass
class LiveServer:
    """The running server: its address, token and event hub, and what it serves."""

    url: str
    token: str
    hub: Any
    store: Path
    flight_id: str
    flight_dir: Path


@dataclass
class Ui:
    """A page on the server, with what it logged and what it requested."""

    page: Any
    server: LiveServer
    console_errors: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)
    shots: Path | None = None

    def open(self, fragment: str = "") -> float:
        """Load the UI and wait until it says it is ready; returns the seconds it took."""
        t0 = time.perf_counter()
        self.page.goto(self.server.url + "/" + fragment)
        self.page.wait_for_selector("body[data-ready='true']", timeout=WAIT_S * 1000)
        return time.perf_counter() - t0

    def sign_in(self) -> None:
        """Type the server's token into the page's token field, as a user pastes it."""
        self.page.fill("#token", self.server.token)
        self.page.press("#token", "Enter")

    def offsite(self) -> list[str]:
        """The requests that went anywhere but the test server on 127.0.0.1."""
        own = urlsplit(self.server.url).netloc
        return [
            u for u in self.requests if urlsplit(u).scheme not in ("data", "blob")
            and urlsplit(u).netloc != own
        ]  # fmt: skip

    def unexpected_console_errors(self) -> list[str]:
        """The console errors, less the failed WebSocket handshakes when uvicorn has no
        WebSocket library (see :func:`ws_library`)."""
        if ws_library() is not None:
            return list(self.console_errors)
        return [e for e in self.console_errors if "/ws' failed" not in e]

    def snap(self, name: str) -> None:
        """Save a screenshot as ``<SKYQUERY_SCREENSHOTS>/<name>.png`` when asked to."""
        if self.shots is not None:
            self.shots.mkdir(parents=True, exist_ok=True)
            self.page.screenshot(path=str(self.shots / f"{name}.png"))

    def set_program(self, source: str) -> None:
        """Replace the editor's text as a user would: select all, delete, then type."""
        area = self.page.locator("#source")
        area.click()
        area.press("Control+a")
        area.press("Delete")
        area.press_sequentially(source)


def marker_centre(ui: Ui, drone_id: str) -> tuple[float, float]:
    """The screen position (px) of the drone's arrow on the map."""
    box = ui.page.locator(f".leaflet-marker-icon[data-drone='{drone_id}']").bounding_box()
    if box is None:
        raise AssertionError(f"drone {drone_id}'s marker is not on the page")
    return box["x"] + box["width"] / 2, box["y"] + box["height"] / 2


def utc_label(t_s: float) -> str:
    """How the page writes a time (layers.js ``utcTime``): ``2024-05-14 14:00:01 UTC``."""
    return datetime.fromtimestamp(math.floor(t_s), UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


def value_label(v: float) -> str:
    """How a legend writes a value (colors.js ``formatValue``): integers as they are, others
    with three significant digits, very large or small ones as ``1.23e+4``."""
    if float(v).is_integer():
        return str(int(v))
    if abs(v) >= 1000 or abs(v) < 0.01:
        mantissa, exp = f"{v:.2e}".split("e")
        return f"{mantissa}e{'-' if exp[0] == '-' else '+'}{int(exp[1:])}"
    text = f"{v:.3g}"
    return text.rstrip("0").rstrip(".") if "." in text else text


def capture_flight(folder: Path) -> tuple[Path, Path]:
    """Simulate one short flight into ``folder`` and ingest it into a new store there, with
    the CLI as a user would; returns ``(store, flight_dir)``."""
    from skyquery.cli.app import main

    flight_dir = folder / "flight1"
    args = ["simulate", "--world", str(WORLD), "--route", str(ROUTE), "--minutes", "0.1",
            "--scale", "0.1", "--fps", "5", "--seed", "3", "--flight-id", FLIGHT_ID,
            "--out", str(flight_dir)]  # fmt: skip
    if main(args) != 0:
        raise RuntimeError(f"skyquery simulate failed for {flight_dir}")
    store = folder / "project.duckdb"
    if main(["ingest", str(flight_dir), "--store", str(store)]) != 0:
        raise RuntimeError(f"skyquery ingest failed for {flight_dir}")
    return store, flight_dir


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def on_uvicorn(app: Any) -> Iterator[str]:
    """``app`` on uvicorn in a thread on a free port of 127.0.0.1; its base URL."""
    import uvicorn

    port = _free_port()
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error"))
    thread = threading.Thread(target=srv.run, name="skyquery-ui-server", daemon=True)
    thread.start()
    deadline = time.monotonic() + WAIT_S
    while not srv.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError(f"the server did not start on 127.0.0.1:{port}")
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        srv.should_exit = True
        thread.join(timeout=WAIT_S)


@contextlib.contextmanager
def serve(store: Path, flight_dir: Path) -> Iterator[LiveServer]:
    """The real app (:func:`skyquery.server.app.create_app`) on uvicorn, in a thread, on a
    free port of 127.0.0.1, with a fresh token; stopped on exit."""
    from skyquery.server.app import create_app

    token = secrets.token_hex(16)
    app = create_app(store, token=token)
    with on_uvicorn(app) as url:
        yield LiveServer(
            url=url,
            token=token,
            hub=app.state.server.hub,
            store=store,
            flight_id=FLIGHT_ID,
            flight_dir=flight_dir,
        )
