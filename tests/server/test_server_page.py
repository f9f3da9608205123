"""The web UI's page and files: the first screen's reads inlined, static files from memory."""

from __future__ import annotations

import gzip
import json
import re
from pathlib import Path
from typing import Any

import xstatic.pkg.leaflet

from skyquery.server.app import STATIC_DIR
from skyquery.server.page import BOOTSTRAP_ID, index_html


def _bootstrap(html: str) -> dict[str, Any]:
    m = re.search(rf'<script type="application/json" id="{BOOTSTRAP_ID}">(.*?)</script>', html)
    assert m is not None, "no bootstrap in the page"
    return dict(json.loads(m.group(1)))


def test_page_inlines_what_the_first_reads_answer(client) -> None:  # type: ignore[no-untyped-def]
    """``/`` carries the six first-screen lists exactly as their routes answer them, and
    the vocabulary file, before ``</head>``; it is never cached."""
    r = client.get("/")
    assert r.status_code == 200 and r.headers["cache-control"] == "no-store"
    boot = _bootstrap(r.text)
    assert r.text.index(BOOTSTRAP_ID) < r.text.index("</head>")
    for key in ("regions", "flights", "programs", "dataframes", "jobs", "drones"):
        assert boot[key] == client.get(f"/api/{key}").json()[key], key
    assert boot["flights"] and boot["regions"]
    assert boot["vocabulary"] == json.loads((STATIC_DIR / "dsl_vocabulary.json").read_text())


def test_bootstrap_cannot_close_its_script_early() -> None:
    """A ``</script>`` inside a value (a program's source) stays inside the JSON."""
    html = index_html("<head></head>", {"programs": [{"source": "a = 1 </script><b>"}]})
    boot = _bootstrap(html)
    assert boot["programs"][0]["source"] == "a = 1 </script><b>"
    assert html.count("</script>") == 1


def test_static_files_gzip_etag_and_304(client) -> None:  # type: ignore[no-untyped-def]
    """A static file is the file's bytes (gzip-encoded when accepted: 9, no mtime),
    with an ETag that a revalidation answers with 304; Leaflet's files come the same way."""
    body = (STATIC_DIR / "js" / "main.js").read_bytes()
    plain = client.get("/static/js/main.js", headers={"Accept-Encoding": "identity"})
    assert plain.status_code == 200 and plain.content == body
    assert "javascript" in plain.headers["content-type"]
    packed = client.get("/static/js/main.js", headers={"Accept-Encoding": "gzip"})
    etag = plain.headers["etag"]
    assert plain.headers["cache-control"] == "no-cache"
    again = client.get("/static/js/main.js", headers={"If-None-Match": etag})
    assert again.status_code == 304 and again.content == b""
    assert packed.headers["content-encoding"] == "gzip" and packed.content == body
    assert int(packed.headers["content-length"]) == len(gzip.compress(body, 9, mtime=0))
    leaflet = client.get("/vendor/leaflet/leaflet.js", headers={"Accept-Encoding": "identity"})
    lib = Path(xstatic.pkg.leaflet.BASE_DIR)
    assert leaflet.content == (lib / "leaflet.js").read_bytes()
    assert leaflet.headers["cache-control"] == "max-age=86400"


def test_static_paths_outside_the_folder_are_refused(client) -> None:  # type: ignore[no-untyped-def]
    """A missing file is 404 and a path out of the folder 4xx, both in the one error shape."""
    r = client.get("/static/js/nope.js")
    assert r.status_code == 404 and r.json()["ok"] is False
    for path in ("/static/..%2F..%2Fapp.py", "/static/%2E%2E/%2E%2E/etc/passwd",
                 "/vendor/leaflet/..%2F..%2F..%2Fetc%2Fpasswd"):  # fmt: skip
        r = client.get(path)
        assert 400 <= r.status_code < 500 and r.json()["ok"] is False, path
