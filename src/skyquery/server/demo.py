"""The served demo: the web UI on ``http://127.0.0.1:8080`` while the closed loop runs.

``skyquery demo`` (``make demo``) without ``--headless`` calls :func:`serve_demo`: one process
holds the store (``<out>/skyquery.duckdb``) and runs both the server (uvicorn, on a thread of
its own) and the loop (:class:`~skyquery.server.loop_host.LoopHost`, on another), while the
main thread waits for SIGINT or SIGTERM. It runs until stopped (with ``rounds`` set, until
the loop has flown them). On Ctrl-C the server stops taking requests, the loop finishes the
round in flight (up to ``stop_timeout_s``; a second Ctrl-C leaves at once), the store is
closed, the matrices are drawn as the headless demo draws them, and the call returns
normally, so the command exits 0. The output folder follows the headless demo's rules
(:func:`skyquery.pipeline.demo.check_out_dir`).
"""

from __future__ import annotations

import contextlib
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from skyquery.errors import ParamError
from skyquery.pipeline.demo import DemoParams, check_out_dir, claimed, draw_maps
from skyquery.server.loop_host import LoopHost, LoopHostParams

#: Seconds the loop may take to finish its round after Ctrl-C.
STOP_TIMEOUT_S = 90.0


@dataclass(frozen=True)
class ServedDemo:
    """What a served demo did: the loop's summary (None when it was stopped mid-round),
    the error the loop stopped with, and the PNGs drawn at the end."""

    out_dir: Path
    url: str
    loop: Any  # skyquery.pipeline.loop.LoopSummary | None
    error: str | None
    maps: dict[str, Path]


def check_port_free(host: str, port: int) -> None:
    """ParamError unless ``host:port`` can be bound now (a clear line, not uvicorn's exit)."""
    if not 1 <= port <= 65535:
        raise ParamError(f"expected --port in 1..65535, got {port}")
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as e:
            raise ParamError(
                f"expected a free port to serve on, got {host}:{port} in use or not bindable "
                f"({e.strerror}); choose another --port"
            ) from None


def serve_demo(
    out: Path,
    params: DemoParams,
    *,
    token: str,
    host: str = "127.0.0.1",
    port: int = 8080,
    on_line: Callable[[str], None] | None = None,
    host_params: LoopHostParams | None = None,
    stop_timeout_s: float = STOP_TIMEOUT_S,
    stop_event: threading.Event | None = None,
) -> ServedDemo:
    """Serve the UI and run the loop until stopped (see the module docstring).

    ``on_line`` gets a line at start (the address) and after every round. It runs until
    SIGINT or SIGTERM (on the main thread), until ``stop_event`` is set, or, when
    ``params.rounds`` is set, until the loop has flown them.
    """
    import uvicorn

    from skyquery.server.app import create_app

    say = on_line or (lambda line: None)
    check_out_dir(out)
    check_port_free(host, port)
    url = f"http://{host}:{port}/"
    stop = stop_event or threading.Event()
    with claimed(out), _signals_set(stop):
        store = out / "skyquery.duckdb"
        app = create_app(store, token=token)
        ctx = app.state.server
        try:
            lh = LoopHost(ctx, app.state.tiles, store, out / "loop", params.loop(),
                          host=host_params, on_line=say)  # fmt: skip
            server = uvicorn.Server(uvicorn.Config(app, host=host, port=port, log_level="warning"))
            # uvicorn on a thread of its own leaves the signals to this one: its own handlers
            # would raise the signal again once it stopped, before the loop could stop.
            thread = threading.Thread(target=server.run, name="skyquery-demo-http", daemon=True)
            lh.start()
            thread.start()
            while not server.started:
                if not thread.is_alive():
                    raise ParamError(f"expected the server to start on {url}, it did not")
                time.sleep(0.05)
            say(f"serving the demo on {url} (Ctrl-C to stop)")
            # Until stopped; a loop of a fixed number of rounds ends the demo when it ends.
            while not stop.wait(0.5) and thread.is_alive():
                if params.rounds is not None and not lh.running:
                    break
            if lh.running:
                say("stopping: the loop finishes its round (Ctrl-C again to leave now)")
            server.should_exit = True
            thread.join(timeout=10.0)
            try:
                lh.stop(stop_timeout_s)
            except KeyboardInterrupt:  # the second Ctrl-C: leave the round behind
                say("left the loop mid-round")
        finally:
            ctx.close()
    maps = draw_maps(out / "loop", out, params.world_seed) if lh.summary is not None else {}
    return ServedDemo(out, url, lh.summary, lh.error, maps)


@contextlib.contextmanager
def _signals_set(stop: threading.Event) -> Iterator[None]:
    """SIGINT and SIGTERM set ``stop`` (a second one raises KeyboardInterrupt); on the main
    thread only (elsewhere the caller sets ``stop``)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handle(signum: int, frame: Any) -> None:
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()

    old = {sig: signal.signal(sig, handle) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
