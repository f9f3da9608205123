"""The web UI's page and files, served for a fast first load.

Measured in headless Chromium against a local server (``tests/browser/measure_ui.py``), the
first load was spent waiting, not computing: 22 requests before the page was ready, six at a
time (the browser's limit per host), each answered through a thread of the server's pool. So:

* **the first screen's reads are in the page**: ``/`` inlines what the page would fetch
  first (the DSL vocabulary and ``/api/regions``, ``flights``, ``programs``,
  ``dataframes``, ``jobs``, ``drones``, the same JSON as those routes) as one
  ``<script type="application/json" id="skyquery-bootstrap">``; the page uses each once
  and asks the API from then on;
* **static files come from memory**: :class:`StaticCache` reads each file of ``static/`` and
  of Leaflet once, keeps it with its gzip encoding and an ETag, and answers on the event
  loop (no thread, no disk): gzip when the browser accepts it, ``304`` for a matching
  ``If-None-Match``, ``Cache-Control: no-cache`` (a reload revalidates, and gets the new
  file after an upgrade) for our files and a day's ``max-age`` for Leaflet's.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import mimetypes
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fastapi import Request
from fastapi.responses import Response

from skyquery.errors import NotFoundError, SkyQueryError
from skyquery.server.names import child

#: Files smaller than this are sent as they are (gzip would not pay).
GZIP_MIN_BYTES = 1024
#: Where the bootstrap goes in ``index.html``.
BOOTSTRAP_AT = "</head>"
BOOTSTRAP_ID = "skyquery-bootstrap"


@dataclass(frozen=True)
class _File:
    body: bytes
    gzipped: bytes | None
    etag: str
    media_type: str


class StaticCache:
    """The files under ``root``, read once, served from memory (see the module docstring)."""

    def __init__(self, root: Path, cache_control: str) -> None:
        self.root = Path(root)
        self.cache_control = cache_control
        self._lock = threading.Lock()
        self._files: dict[str, _File] = {}

    def _load(self, rel: str) -> _File:
        with self._lock:
            f = self._files.get(rel)
        if f is not None:
            return f
        path = child(self.root, *[p for p in rel.split("/") if p])
        if not path.is_file():
            raise NotFoundError(f"expected a file {rel!r} of the web UI, found none")
        body = path.read_bytes()
        media = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
        if media.startswith("text/") or media in ("application/javascript", "application/json"):
            media += "; charset=utf-8"
        packed = gzip.compress(body, 9, mtime=0) if len(body) >= GZIP_MIN_BYTES else None
        etag = '"' + hashlib.sha256(body).hexdigest()[:20] + '"'
        f = _File(body, packed if packed and len(packed) < len(body) else None, etag, media)
        with self._lock:
            self._files[rel] = f
        return f

    def read(self, rel: str) -> bytes:
        """The bytes of the file ``rel``."""
        return self._load(rel).body

    def response(self, rel: str, request: Request) -> Response:
        """The file ``rel`` (a path below ``root``) for ``request``."""
        f = self._load(rel)
        headers = {"ETag": f.etag, "Cache-Control": self.cache_control, "Vary": "Accept-Encoding"}
        if request.headers.get("if-none-match") == f.etag:
            return Response(status_code=304, headers=headers)
        if f.gzipped is not None and "gzip" in request.headers.get("accept-encoding", ""):
            headers["Content-Encoding"] = "gzip"
            return Response(f.gzipped, media_type=f.media_type, headers=headers)
        return Response(f.body, media_type=f.media_type, headers=headers)


#: The first screen's reads: bootstrap key -> route function name in ``skyquery.server.api``.
FIRST_READS: tuple[tuple[str, str, str], ...] = (
    ("regions", "regions", "list_regions"),
    ("flights", "flights", "list_flights"),
    ("programs", "programs", "list_programs"),
    ("dataframes", "dataframes", "list_dataframes"),
    ("jobs", "jobs", "list_jobs"),
    ("drones", "drones", "list_drones"),
)


def first_reads(request: Request) -> dict[str, Any]:
    """What the page reads first, by key: each route's list, as that route answers it. A
    read that fails is left out (the page asks the API for it and shows its error)."""
    import importlib

    out: dict[str, Any] = {}
    for key, module, func in FIRST_READS:
        route: Callable[[Request], dict[str, Any]] = getattr(
            importlib.import_module(f"skyquery.server.api.{module}"), func
        )
        try:
            out[key] = route(request)[key]
        except SkyQueryError:
            continue
    return out


def index_html(template: str, bootstrap: dict[str, Any]) -> str:
    """``template`` with ``bootstrap`` inlined as JSON before ``</head>``."""
    # "</" in a string would end the script element early; JSON allows "<\/" for it.
    data = json.dumps(bootstrap, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    tag = f'<script type="application/json" id="{BOOTSTRAP_ID}">{data}</script>\n  '
    at = template.rfind(BOOTSTRAP_AT)
    if at < 0:
        raise NotFoundError(f"expected {BOOTSTRAP_AT} in the web UI's index.html, found none")
    return template[:at] + tag + template[at:]
