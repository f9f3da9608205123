"""Programs: saving, checking with line:col errors, deleting; names that are not paths."""

from __future__ import annotations

from _server_fixtures import AUTH, PROGRAM


def test_program_is_created_then_replaced_and_listed(client) -> None:  # type: ignore[no-untyped-def]
    """POST creates (201), the same name again replaces (200); GET and the list show it."""
    r = client.post("/api/programs", json={"name": "parking", "source": PROGRAM}, headers=AUTH)
    assert r.status_code == 201
    body = r.json()["program"]
    assert body["name"] == "parking" and body["source"] == PROGRAM
    assert body["check"]["valid"] and body["check"]["statements"] == 6
    assert [d["type"] for d in body["check"]["dataframes"]] == [
        "Detections",
        "Sequences",
        "Sequences",
        "Matrix",
        "Matrix",
        "Matrix",
    ]
    r = client.post("/api/programs", json={"name": "parking", "source": "x = Oops("}, headers=AUTH)
    assert r.status_code == 200 and r.json()["program"]["check"]["valid"] is False
    assert client.get("/api/programs/parking").json()["program"]["source"] == "x = Oops("
    assert [p["name"] for p in client.get("/api/programs").json()["programs"]] == ["parking"]


def test_check_reports_the_typo_at_its_line_and_column(client) -> None:  # type: ignore[no-untyped-def]
    """A misspelt operator on line 2 comes back at 2:8 with the nearest name as the hint."""
    src = "cars = ObjectDetection(Video, 'car_model')\ntrax = ObjectTrackin(cars)\n"
    r = client.post("/api/check", json={"source": src, "name": "mine"})
    assert r.status_code == 200
    body = r.json()
    assert body["ok"] is True and body["valid"] is False
    (err,) = body["errors"]
    assert (err["line"], err["col"]) == (2, 8)
    assert "ObjectTrackin" in err["message"] and err["hint"].startswith(
        "did you mean 'ObjectTracking'"
    )
    assert err["source_line"] == "trax = ObjectTrackin(cars)"
    assert err["text"].startswith("mine.sky:2:8: ")
    # The alias under /api/programs gives the same answer.
    assert client.post("/api/programs/check", json={"source": src, "name": "mine"}).json() == body


def test_check_knows_the_stores_models(client) -> None:  # type: ignore[no-untyped-def]
    """A model with no detections in the store is an error; an alias to one that has is not."""
    src = "cars = ObjectDetection(Video, 'bus_model')\n"
    err = client.post("/api/check", json={"source": src}).json()["errors"][0]
    assert (err["line"], err["col"]) == (1, 31) and "bus_model" in err["message"]
    ok = client.post("/api/check", json={"source": src, "models": {"bus_model": "car_model"}})
    assert ok.json()["valid"] is True and ok.json()["dataframes"] == [
        {"name": "cars", "type": "Detections"}
    ]


def test_check_of_a_syntax_error_points_at_it(client) -> None:  # type: ignore[no-untyped-def]
    """An unclosed call is a syntax error with a position on its line."""
    err = client.post("/api/check", json={"source": "cars = ObjectDetection(Video, 'm'\n"}).json()[
        "errors"
    ][0]
    assert err["line"] in (1, 2) and err["col"] >= 1 and err["message"]


def test_delete_removes_the_program(client) -> None:  # type: ignore[no-untyped-def]
    """DELETE removes it; a second DELETE and a GET are 404 in the error shape."""
    client.post("/api/programs", json={"name": "p1", "source": PROGRAM}, headers=AUTH)
    assert client.delete("/api/programs/p1", headers=AUTH).json() == {"ok": True, "deleted": "p1"}
    r = client.get("/api/programs/p1")
    assert r.status_code == 404
    assert r.json() == {"ok": False, "error": "expected a program 'p1', found none", "status": 404}
    assert client.delete("/api/programs/p1", headers=AUTH).status_code == 404


def test_bad_program_names_are_refused_before_any_file(client) -> None:  # type: ignore[no-untyped-def]
    """A name like ../../etc/passwd, .hidden or one with a slash is a 422, and no file appears."""
    data_dir = client.app.state.server.data_dir
    before = sorted(p.relative_to(data_dir) for p in data_dir.rglob("*"))
    for name in ("../../etc/passwd", ".hidden", "a/b", "a..b", "", "x" * 200, "-dash"):
        r = client.post("/api/programs", json={"name": name, "source": PROGRAM}, headers=AUTH)
        assert r.status_code == 422, name
        assert r.json()["ok"] is False and r.json()["status"] == 422
    assert sorted(p.relative_to(data_dir) for p in data_dir.rglob("*")) == before
    r = client.post("/api/check", json={"source": PROGRAM, "name": "../x"})
    assert r.status_code == 422 and "program name" in r.json()["error"]
