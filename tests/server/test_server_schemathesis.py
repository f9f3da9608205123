"""A bounded schemathesis run against /openapi.json: no input gives a 500 or breaks the shape."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import schemathesis
from _server_fixtures import AUTH, PROGRAM, TOKEN, make_store, write_test_video
from hypothesis import HealthCheck, settings

from skyquery.server import create_app

_TMP = Path(tempfile.mkdtemp(prefix="skyquery-schemathesis-"))
_APP = create_app(
    make_store(_TMP / "s.duckdb", 1, write_test_video(_TMP / "v.mp4", 20, 10)),
    token=TOKEN,
    max_upload_bytes=200_000,
)
_APP.state.server.programs.save("parking", PROGRAM)
schema = schemathesis.openapi.from_asgi("/openapi.json", _APP)


def teardown_module() -> None:
    """Close the app's store and remove its folder."""
    _APP.state.server.close()
    shutil.rmtree(_TMP, ignore_errors=True)


@schema.parametrize()
@settings(max_examples=3, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_no_input_gives_a_server_error(case) -> None:  # type: ignore[no-untyped-def]
    """Every operation, given generated inputs and the token, answers < 500 in the shape."""
    r = case.call(headers=AUTH)
    assert r.status_code < 500, (case.method, case.formatted_path, r.status_code, r.text[:300])
    if r.status_code >= 400:
        body = r.json()
        assert (
            body["ok"] is False
            and body["status"] == r.status_code
            and isinstance(body["error"], str)
        )
