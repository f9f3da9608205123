"""The token on every mutating route, one error shape everywhere, and names that are not paths."""

from __future__ import annotations

import re

import pytest
from _server_fixtures import AUTH, TOKEN

from skyquery.errors import ParamError
from skyquery.server.auth import resolve_token

MUTATING = ("post", "put", "patch", "delete")
#: Mutating by method, but reads: checking a source changes nothing.
READ_POSTS = {"/api/check"}


def _fill(path: str) -> str:
    return re.sub(r"\{[^}]+\}", "x1", path)


def test_every_mutating_route_needs_the_token(client) -> None:  # type: ignore[no-untyped-def]
    """Each POST/PUT/DELETE of the spec answers 401 without a token and with a wrong one."""
    spec = client.get("/openapi.json").json()
    routes = [(m, p) for p, ops in spec["paths"].items() for m in ops if m in MUTATING]
    assert len(routes) >= 6
    for method, path in routes:
        if path in READ_POSTS:
            continue
        for headers in ({}, {"Authorization": "Bearer not-the-token"}, {"Authorization": TOKEN}):
            r = client.request(method, _fill(path), headers=headers, json={})
            assert r.status_code == 401, (method, path, headers)
            body = r.json()
            assert (
                body["ok"] is False
                and body["status"] == 401
                and "Authorization: Bearer" in body["error"]
            )
            assert r.headers["www-authenticate"] == "Bearer"


def test_reads_need_no_token(client) -> None:  # type: ignore[no-untyped-def]
    """Every GET without parameters in the spec answers 200 with no token."""
    spec = client.get("/openapi.json").json()
    for path, ops in spec["paths"].items():
        if "get" in ops and "{" not in path:
            assert client.get(path).status_code == 200, path
    assert client.post("/api/check", json={"source": "a = ConstRates()\n"}).json()["valid"] is True


def test_token_comes_from_the_environment_or_is_generated() -> None:
    """$SKYQUERY_TOKEN is used when set; otherwise a fresh random token each time."""
    assert resolve_token({"SKYQUERY_TOKEN": "abcdefgh123"}) == ("abcdefgh123", False)
    a, gen_a = resolve_token({})
    b, _ = resolve_token({})
    assert gen_a and a != b and len(a) >= 24
    with pytest.raises(ParamError, match="expected a token of 8 to 256 printable ASCII"):
        resolve_token({"SKYQUERY_TOKEN": "short"})


def test_errors_have_one_shape(client) -> None:  # type: ignore[no-untyped-def]
    """404, 405, 422 (validation and bad JSON) and SkyQuery errors all give {ok, error, status}."""
    cases = [
        (client.get("/api/nowhere"), 404),
        (client.put("/api/flights", headers=AUTH), 405),
        (client.post("/api/programs", json={"name": "p"}, headers=AUTH), 422),
        (
            client.post(
                "/api/programs",
                content=b"{not json",
                headers={**AUTH, "content-type": "application/json"},
            ),
            422,
        ),
        (client.get("/api/flights/nope"), 404),
        (client.get("/tiles/99/0/0.png"), 404),
        (client.get("/tiles/1/0/0.png?layers=satellite"), 422),
    ]
    for r, status in cases:
        assert r.status_code == status, r.text
        body = r.json()
        assert (
            set(body) == {"ok", "error", "status"}
            and body["ok"] is False
            and body["status"] == status
        )
        assert "\n" not in body["error"] and "Traceback" not in body["error"]
    assert cases[2][0].json()["error"] == "body.source: Field required"


def test_a_bug_is_a_500_in_the_same_shape_without_a_traceback(client) -> None:  # type: ignore[no-untyped-def]
    """An exception no handler expects gives 500 with the shape and no internals."""

    def boom() -> None:
        raise ZeroDivisionError("secret internals")

    client.app.add_api_route("/api/test-boom", boom)
    r = client.get("/api/test-boom")
    assert r.status_code == 500
    assert r.json() == {
        "ok": False,
        "status": 500,
        "error": "internal error (ZeroDivisionError) on /api/test-boom: this is a bug",
    }


TRAVERSAL = "../../etc/passwd"


@pytest.mark.parametrize(
    "method,path,body",
    [
        ("get", "/api/flights/{n}", None),
        ("get", "/api/flights/{n}/thumbnail.png", None),
        ("get", "/api/flights/{n}/track.geojson", None),
        ("get", "/api/regions/{n}", None),
        ("get", "/api/regions/lot/layers/{n}.png", None),
        ("get", "/api/programs/{n}", None),
        ("delete", "/api/programs/{n}", None),
        ("post", "/api/programs/{n}/run", {}),
        ("get", "/api/dataframes/{n}/raw", None),
        ("get", "/api/dataframes/p/{n}/rows", None),
        ("get", "/api/dataframes/p/{n}/csv", None),
        ("get", "/api/jobs/{n}", None),
        ("get", "/api/drones/{n}", None),
        ("get", "/api/drones/{n}/log", None),
        ("get", "/tiles/1/0/0.png?region={n}", None),
        ("post", "/api/programs", {"name": TRAVERSAL, "source": "a = ConstRates()"}),
        ("post", "/api/check", {"name": TRAVERSAL, "source": "a = ConstRates()"}),
    ],
)
def test_path_traversal_in_any_parameter_is_4xx(client, method: str, path: str, body) -> None:  # type: ignore[no-untyped-def]
    """../../etc/passwd, raw or percent-encoded, in any parameter is answered 4xx, never 200/500."""
    for name in (TRAVERSAL, TRAVERSAL.replace("/", "%2F"), "..%2F..%2Fetc%2Fpasswd"):
        url = path.replace("{n}", name)
        r = client.request(method, url, headers=AUTH, json=body)
        assert 400 <= r.status_code < 500, (url, r.status_code)
        assert r.json()["ok"] is False
        assert "root:" not in r.text
