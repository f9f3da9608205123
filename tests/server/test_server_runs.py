"""Running a program on the captured flights: the job, and dataframes equal to `skyquery run`."""

from __future__ import annotations

import json
import math
import threading
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from _server_fixtures import AUTH, PROGRAM, START_T, make_store, wait_job


def _nan_to_none(rows: list[dict]) -> list[dict]:  # type: ignore[type-arg]
    def fix(v):  # type: ignore[no-untyped-def]
        if isinstance(v, float) and not math.isfinite(v):
            return None
        return [fix(x) for x in v] if isinstance(v, list) else v

    return [{k: fix(v) for k, v in r.items()} for r in rows]


@pytest.fixture()
def ran(client):  # type: ignore[no-untyped-def]
    """The client after program 'parking' ran to completion; returns (client, job)."""
    client.post("/api/programs", json={"name": "parking", "source": PROGRAM}, headers=AUTH)
    r = client.post("/api/programs/parking/run", json={}, headers=AUTH)
    assert r.status_code == 202 and r.json()["job"]["state"] in ("queued", "running")
    return client, wait_job(client, r.json()["job"]["id"])


def test_run_job_finishes_with_the_runs_counts(ran) -> None:  # type: ignore[no-untyped-def]
    """The job ends done with both flights processed and every dataframe's row count."""
    _, job = ran
    assert job["state"] == "done" and job["error"] is None and job["progress"] == 1.0
    assert (job["done"], job["total"]) == (2, 2)
    res = job["result"]
    assert (res["new_flights"], res["flights"]) == (2, 2)
    counts = {d["name"]: d["rows"] for d in res["dataframes"]}
    # Two flights x (one parked car + one moving car) x 20 frames; a 4 x 4 grid of 10 m.
    assert counts["cars"] == 80 and counts["priorities"] == 16 and counts["raw"] == 32


def test_dataframes_equal_what_skyquery_run_writes(ran, cli, tmp_path: Path, video: Path) -> None:  # type: ignore[no-untyped-def]
    """Rows (every page) and GeoJSON from the API equal `skyquery run --store` on the same store."""
    client, _ = ran
    db = make_store(tmp_path / "twin.duckdb", 2, video)
    prog = tmp_path / "parking.sky"
    prog.write_text(PROGRAM)
    out = tmp_path / "cli-out"
    code, _, err = cli("run", prog, "--store", db, "--out", out, "--format", "parquet,geojson,csv")
    assert code == 0, err
    listed = {
        (d["program"], d["name"]): d for d in client.get("/api/dataframes").json()["dataframes"]
    }
    assert set(listed) == {
        ("parking", n) for n in ("cars", "tracks", "parked", "raw", "rates", "priorities")
    }
    for name in ("cars", "tracks", "raw", "priorities"):
        table = pq.read_table(out / f"{name}.parquet")
        want = _nan_to_none(table.to_pylist())
        cols = ",".join(table.column_names)
        got: list[dict] = []  # type: ignore[type-arg]
        offset = 0
        while True:
            url = f"/api/dataframes/parking/{name}/rows?offset={offset}&limit=7&columns={cols}"
            page = client.get(url).json()
            got += page["rows"]
            offset += 7
            if offset >= page["total"]:
                break
        assert got == want, name
        gj = client.get(f"/api/dataframes/parking/{name}/geojson").json()
        assert gj == json.loads((out / f"{name}.geojson").read_text()), name
        assert listed[("parking", name)]["rows"] == len(want)
    csv = client.get("/api/dataframes/parking/raw/csv")
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    assert csv.text == (out / "raw.csv").read_text()


def test_time_range_and_filters(ran) -> None:  # type: ignore[no-untyped-def]
    """The matrix's times are the two flights'; t0/t1 keep one flight's rows of rows and GeoJSON."""
    client, _ = ran
    d = client.get("/api/dataframes/parking/raw").json()["dataframe"]
    assert d["type"] == "Matrix" and d["grid"] == {
        "origin_m": [0.0, 0.0],
        "cell_m": 10.0,
        "shape": [4, 4],
    }
    t_f0, t_f1 = START_T + 0.95, START_T + 3600.95  # each flight's last frame
    assert d["t_range"] == [t_f0, t_f1]
    assert client.get("/api/dataframes/parking/raw/times").json()["times"] == [t_f0, t_f1]
    page = client.get(f"/api/dataframes/parking/raw/rows?t0={START_T + 1800}&limit=100").json()
    assert page["total"] == 16 and {r["flight_id"] for r in page["rows"]} == {"f1"}
    gj = client.get(f"/api/dataframes/parking/raw/geojson?t1={START_T + 1800}").json()
    assert len(gj["features"]) == 16 and {f["properties"]["flight_id"] for f in gj["features"]} == {
        "f0"
    }
    # Sequences overlap the range: the moving car of f1 only.
    seqs = client.get(f"/api/dataframes/parking/tracks/rows?t0={START_T + 3600.5}").json()
    assert seqs["total"] == 2 and {r["flight_id"] for r in seqs["rows"]} == {"f1"}


def test_priorities_lists_the_priority_matrix(ran) -> None:  # type: ignore[no-untyped-def]
    """/api/priorities has the Aggregate(..., Priority) dataframe with all 16 cells."""
    client, _ = ran
    (p,) = client.get("/api/priorities").json()["priorities"]
    assert (p["program"], p["dataframe"], p["rows"]) == ("parking", "priorities", 16)
    assert sorted((c["i"], c["j"]) for c in p["cells"]) == [
        (i, j) for i in range(4) for j in range(4)
    ]


def test_a_second_run_processes_no_new_flight_and_keeps_the_rows(ran) -> None:  # type: ignore[no-untyped-def]
    """Run again with no new flight: 0 new flights, the same rows."""
    client, _ = ran
    before = client.get("/api/dataframes/parking/raw/rows?limit=100").json()["rows"]
    r = client.post("/api/programs/parking/run", headers=AUTH)
    job = wait_job(client, r.json()["job"]["id"])
    assert job["state"] == "done" and job["result"]["new_flights"] == 0
    assert client.get("/api/dataframes/parking/raw/rows?limit=100").json()["rows"] == before


def test_run_refuses_a_program_that_does_not_check(client) -> None:  # type: ignore[no-untyped-def]
    """A draft with an error is refused at once (422, its file:line:col), an unknown one is 404."""
    client.post("/api/programs", json={"name": "bad", "source": "x = Nope(Video)\n"}, headers=AUTH)
    r = client.post("/api/programs/bad/run", json={}, headers=AUTH)
    assert r.status_code == 422 and r.json()["error"].startswith("bad.sky:1:5: ")
    assert client.post("/api/programs/none/run", json={}, headers=AUTH).status_code == 404
    assert client.get("/api/jobs").json()["jobs"] == []


def test_pages_and_unknown_dataframes_are_checked(ran) -> None:  # type: ignore[no-untyped-def]
    """limit 0 or over 10000 and offset < 0 are 422; an unknown program or name is 404."""
    client, _ = ran
    for q in ("limit=0", "limit=10001", "offset=-1", "t0=abc"):
        r = client.get(f"/api/dataframes/parking/raw/rows?{q}")
        assert r.status_code == 422 and r.json()["ok"] is False, q
    r = client.get("/api/dataframes/parking/nope")
    assert (
        r.status_code == 404
        and "found only cars, parked, priorities, rates, raw, tracks" in r.json()["error"]
    )
    assert client.get("/api/dataframes/other/raw/rows").status_code == 404


def test_cancel_a_running_and_a_queued_job(client) -> None:  # type: ignore[no-untyped-def]
    """A running job stops at its next report, a queued one at once; a finished one is 409."""
    jobs = client.app.state.server.jobs
    gate = threading.Event()

    def slow(report):  # type: ignore[no-untyped-def]
        for k in range(1000):
            report(k, 1000)
            gate.wait(0.01)
        return {}

    running = jobs.submit("test", None, slow)
    queued = jobs.submit("test", None, lambda report: {"ran": True})
    r = client.post(f"/api/jobs/{queued.id}/cancel", headers=AUTH)
    assert r.status_code == 200 and r.json()["job"]["state"] == "cancelled"
    assert client.post(f"/api/jobs/{running.id}/cancel", headers=AUTH).status_code == 200
    job = wait_job(client, running.id, 10)
    assert job["state"] == "cancelled" and job["done"] < 1000
    r = client.post(f"/api/jobs/{running.id}/cancel", headers=AUTH)
    assert r.status_code == 409 and r.json()["error"].endswith("got job j1 cancelled")
    assert wait_job(client, queued.id)["result"] is None
    assert [j["id"] for j in client.get("/api/jobs").json()["jobs"]] == ["j2", "j1"]
    assert client.get("/api/jobs/j9").status_code == 404


def test_a_cancelled_run_writes_nothing(client) -> None:  # type: ignore[no-untyped-def]
    """A run cancelled before its first flight leaves no dataframes behind."""
    ctx = client.app.state.server
    client.post("/api/programs", json={"name": "parking", "source": PROGRAM}, headers=AUTH)
    hold = threading.Event()
    blocker = ctx.jobs.submit("test", None, lambda report: {"held": hold.wait(10)})
    r = client.post("/api/programs/parking/run", json={}, headers=AUTH)
    jid = r.json()["job"]["id"]
    client.post(f"/api/jobs/{jid}/cancel", headers=AUTH)
    hold.set()
    assert wait_job(client, blocker.id)["state"] == "done"
    assert wait_job(client, jid)["state"] == "cancelled"
    assert client.get("/api/dataframes").json()["dataframes"] == []


def test_pages_leave_list_columns_out_unless_asked(ran) -> None:  # type: ignore[no-untyped-def]
    """A Sequences page has its scalar columns by default; columns= picks, an unknown is 422."""
    client, _ = ran
    page = client.get("/api/dataframes/parking/tracks/rows").json()
    assert page["columns"] == [
        "id",
        "flight_id",
        "cls",
        "start_t",
        "end_t",
        "duration_s",
        "length",
        "displacement_m",
    ]
    assert set(page["rows"][0]) == set(page["columns"]) and page["total"] == 4
    two = client.get("/api/dataframes/parking/tracks/rows?columns=id,path_m").json()
    assert two["columns"] == ["id", "path_m"] and len(two["rows"][0]["path_m"]) % 2 == 0
    r = client.get("/api/dataframes/parking/tracks/rows?columns=id,colour")
    assert r.status_code == 422 and r.json()["error"].endswith("got 'colour'")
