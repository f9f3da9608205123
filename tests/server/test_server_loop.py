"""The closed loop hosted in the server's process: what the API and the events show of it.

One real loop (one simulated drone over MAVLink, one 30 s route, video off) runs behind the
app (:class:`skyquery.server.loop_host.LoopHost`); the answers are checked against what the
loop wrote on disk (its flight directory, its Parquet outputs, the simulator's truth) and
against the vehicle's own pad.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest
from _server_fixtures import AUTH, TOKEN, TestClient

from skyquery.server.events import EventHub

#: The smallest loop: one drone, one 30 s route, no hover, on a 12x clock (as the demo test).
LOOP = {"drones": 1, "rounds": 1, "speedup": 12.0, "max_route_s": 30.0, "dwell_s": 0.0}


class RecordingHub(EventHub):
    """An event hub that also keeps every event it published, in order."""

    def __init__(self) -> None:
        super().__init__()
        self.events: list[dict[str, Any]] = []

    def publish(self, event: dict[str, Any]) -> None:
        """Record ``event``, then publish it."""
        self.events.append(event)
        super().publish(event)


@pytest.fixture(scope="module")
def looped(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """A loop of one round behind the app, run to its end: the client, the host, the hub."""
    from skyquery.pipeline.loop import LoopParams
    from skyquery.server.app import create_app
    from skyquery.server.loop_host import LoopHost, LoopHostParams

    d = tmp_path_factory.mktemp("looped")
    hub = RecordingHub()
    app = create_app(d / "s.duckdb", token=TOKEN, hub=hub)
    host = LoopHost(app.state.server, app.state.tiles, d / "s.duckdb", d / "loop",
                    LoopParams(**LOOP), host=LoopHostParams(position_hz=10.0))  # fmt: skip
    host.start()
    assert host.wait(timeout_s=240.0), "the loop did not finish its round in 240 s"
    host.stop()
    with TestClient(app) as client:
        yield {"client": client, "host": host, "hub": hub, "out": d / "loop"}
    app.state.server.close()


def test_loop_round_is_one_finished_job(looped: dict[str, Any]) -> None:
    """The round is a ``loop`` job, done, with the flight it landed, after a ``fly`` and an
    ``engine`` stage."""
    host = looped["host"]
    assert host.error is None and host.summary.rounds == 1
    jobs = looped["client"].get("/api/jobs").json()["jobs"]
    assert [(j["kind"], j["program"], j["state"]) for j in jobs] == [("loop", "parking", "done")]
    assert jobs[0]["result"] == {"round": 1, "flights": 1, "failed": []}
    stages = {e["job"]["stage"] for e in looped["hub"].events if e["type"] == "job"}
    assert {"fly", "engine"} <= stages


def test_tracked_job_reports_and_cannot_be_cancelled() -> None:
    """A tracked job is running at once, reports its stage, refuses a cancel (409, with
    what to do instead) and ends done with its result."""
    from skyquery.server.errors import ConflictError
    from skyquery.server.jobs import JobQueue

    q = JobQueue(EventHub())
    job = q.track("loop", "parking")
    assert job.to_json()["state"] == "running"
    q.progress(job, 1, 3, "fly")
    assert (job.done, job.total, job.stage) == (1, 3, "fly")
    with pytest.raises(ConflictError, match=r"a loop that runs on its own \(stop the demo"):
        q.cancel(job.id)
    q.finish(job, result={"round": 1})
    assert job.to_json()["state"] == "done" and job.result == {"round": 1} and job.stage == "fly"
    q.close()


def test_landed_flight_is_listed_with_its_truth(looped: dict[str, Any]) -> None:
    """The landed flight is in /api/flights (the directory the loop recorded), with the
    simulator's footprint count, its telemetry track, and a ``flight`` event."""
    from skyquery.flight.groundtruth import groundtruth_dir, read_footprints
    from skyquery.flight.io import read_flight_dir

    out: Path = looped["out"]
    [rel] = json.loads((out / "loop.json").read_text())["flights"]
    fdir = out / rel
    client = looped["client"]
    [flight] = client.get("/api/flights").json()["flights"]
    assert flight["id"] == fdir.name and flight["drone"] == "d1"
    assert flight["region"] == "simcity" and flight["media_kind"] == "none"
    assert flight["frame_count"] == len(read_footprints(groundtruth_dir(fdir)))
    tel = read_flight_dir(fdir, require_media=False).telemetry
    [line] = client.get(flight["track_url"]).json()["features"]
    assert line["geometry"]["coordinates"][0] == [float(tel.lon[0]), float(tel.lat[0])]
    assert len(line["geometry"]["coordinates"]) == len(tel)
    feet = client.get(flight["footprints_url"]).json()["features"]
    ts = [f["properties"]["t"] for f in feet]
    assert feet and all(b - a >= 1.0 - 1e-6 for a, b in itertools.pairwise(ts))
    assert flight["thumbnail_url"] is None
    assert client.get(f"/api/flights/{fdir.name}/thumbnail.png").status_code == 404
    assert [e["flight"]["id"] for e in looped["hub"].events if e["type"] == "flight"] == [fdir.name]


def test_dataframes_are_the_loops_outputs(looped: dict[str, Any]) -> None:
    """/api/dataframes serves the loop's Parquet files (same row counts), and the ``rows``
    events' new rows add up to them; running the loop's program through the API is 409."""
    out: Path = looped["out"]
    client = looped["client"]
    frames = {d["name"]: d for d in client.get("/api/dataframes").json()["dataframes"]}
    assert set(frames) == set(looped["host"].summary.rows)
    for name, d in frames.items():
        assert d["program"] == "parking"
        assert d["rows"] == pq.read_metadata(out / "outputs" / f"{name}.parquet").num_rows
    assert frames["priorities"]["priority"] and frames["raw"]["type"] == "Matrix"
    page = client.get("/api/dataframes/parking/raw/rows?limit=5").json()
    assert page["total"] == frames["raw"]["rows"]
    new: dict[str, int] = {}
    for e in looped["hub"].events:
        if e["type"] == "rows":
            new[e["dataframe"]] = new.get(e["dataframe"], 0) + e["new_rows"]
    assert new == {n: d["rows"] for n, d in frames.items()}
    r = client.post("/api/programs/parking/run", headers=AUTH, json={})
    assert r.status_code == 409 and "loop" in r.json()["error"]


def test_drone_flew_and_is_back_on_its_pad(looped: dict[str, Any]) -> None:
    """The drone's sampled positions reached its route's farthest waypoint and came back:
    the last state is idle within 3 m of the pad, with its route; its log has the takeoff."""
    from skyquery.geo.crs import Region

    client = looped["client"]
    [drone] = client.get("/api/drones").json()["drones"]
    route = drone["route"]
    pad = route[0]
    assert route[-1] == pad and len(route) >= 3
    r = client.get("/api/regions/simcity").json()["region"]
    region = Region(r["name"], r["anchor_lon"], r["anchor_lat"])
    px, py = region.to_local([pad[0]], [pad[1]])
    far = 0.0
    states = []
    for e in looped["hub"].events:
        if e["type"] == "drone":
            d = e["drone"]
            x, y = region.to_local([d["lon"]], [d["lat"]])
            far = max(far, math.hypot(x[0] - px[0], y[0] - py[0]))
            if not states or states[-1] != d["state"]:
                states.append(d["state"])
    rx, ry = region.to_local([p[0] for p in route], [p[1] for p in route])
    farthest_wp = max(math.hypot(a - px[0], b - py[0]) for a, b in zip(rx, ry, strict=True))
    # Within a waypoint's acceptance radius (2 m) and the GPS error of reaching it (3 m).
    assert far > farthest_wp - 5.0 and farthest_wp > 20.0, (far, farthest_wp)
    x, y = region.to_local([drone["lon"]], [drone["lat"]])
    assert drone["state"] == "idle" and math.hypot(x[0] - px[0], y[0] - py[0]) < 3.0
    # The mission's states in its flying order (skyquery.fleet.mission.State), back to idle.
    assert states[:5] == ["idle", "preflight", "takeoff", "survey", "return"], states
    assert states[-1] == "idle" and "failed" not in states
    log = client.get("/api/drones/d1/log").json()["log"]
    assert any(e["state"] == "takeoff" for e in log)


def test_city_is_served_as_a_region_with_layers(looped: dict[str, Any]) -> None:
    """The simulated city is a region with its four layers, and a tile over its centre
    paints the roads' colour."""
    import io

    import numpy as np
    from PIL import Image

    from skyquery.server.tiles import LAYER_COLOURS

    client = looped["client"]
    [region] = client.get("/api/regions").json()["regions"]
    assert region["name"] == "simcity"
    assert region["layers"] == ["crosswalks", "cycling-lanes", "parking-stalls", "roads"]
    w, s, e, n = region["bounds_lonlat"]
    z = 17
    lon, lat = (w + e) / 2, (s + n) / 2
    x = int((lon + 180.0) / 360.0 * 2**z)
    y = int((1 - math.asinh(math.tan(math.radians(lat))) / math.pi) / 2 * 2**z)
    png = client.get(f"/tiles/{z}/{x}/{y}.png?layers=basemap").content
    rgba = np.asarray(Image.open(io.BytesIO(png)))
    assert (rgba.reshape(-1, 4) == LAYER_COLOURS["roads"]).all(axis=1).any()
