"""Live events: drones from the hub on REST and the WebSocket; rows and job events of a run."""

from __future__ import annotations

import pytest
from _server_fixtures import AUTH, PROGRAM, TOKEN, wait_job

from skyquery.errors import ParamError
from skyquery.server.events import DroneState, EventHub

D1 = DroneState(
    "d1",
    "waypoints",
    1700000000.0,
    8.6801,
    50.1101,
    alt_m=60.0,
    yaw_deg=90.0,
    battery_frac=0.75,
    route_lonlat=[(8.68, 50.11), (8.681, 50.11), (8.681, 50.111)],
)


def test_drones_come_from_the_hub(client) -> None:  # type: ignore[no-untyped-def]
    """A published state is served as the drone, its route as a LineString, its states as a log."""
    hub: EventHub = client.app.state.server.hub
    assert client.get("/api/drones").json() == {"ok": True, "drones": []}
    hub.publish_drone(DroneState("d1", "takeoff", 1699999990.0, 8.68, 50.11))
    hub.publish_drone(D1)
    hub.log_drone("d1", 1700000001.0, "waypoints", "reached waypoint 1 of 3")
    (d,) = client.get("/api/drones").json()["drones"]
    assert d == {
        "id": "d1",
        "state": "waypoints",
        "t": 1700000000.0,
        "lon": 8.6801,
        "lat": 50.1101,
        "alt_m": 60.0,
        "yaw_deg": 90.0,
        "battery_frac": 0.75,
        "route": [[8.68, 50.11], [8.681, 50.11], [8.681, 50.111]],
    }
    assert client.get("/api/drones/d1").json()["drone"] == d
    (line,) = client.get("/api/drones/d1/route").json()["features"]
    assert line["geometry"] == {"type": "LineString", "coordinates": d["route"]}
    log = client.get("/api/drones/d1/log").json()["log"]
    assert [(e["state"], e["message"]) for e in log] == [
        ("takeoff", "state takeoff"),
        ("waypoints", "state waypoints"),
        ("waypoints", "reached waypoint 1 of 3"),
    ]
    assert client.get("/api/drones/d2").status_code == 404


def test_websocket_sends_the_current_drones_then_new_events(client) -> None:  # type: ignore[no-untyped-def]
    """On connect: one drone event per drone; then each published state, in order."""
    hub: EventHub = client.app.state.server.hub
    hub.publish_drone(D1)
    with client.websocket_connect("/ws") as ws:
        assert ws.receive_json() == {"type": "drone", "drone": D1.to_json()}
        for k in range(3):
            hub.publish_drone(
                DroneState("d1", "waypoints", 1700000001.0 + k, 8.6802 + 1e-4 * k, 50.1101)
            )
        lons = [ws.receive_json()["drone"]["lon"] for _ in range(3)]
        assert lons == pytest.approx([8.6802, 8.6803, 8.6804])


def test_websocket_streams_a_runs_job_and_rows_events(client) -> None:  # type: ignore[no-untyped-def]
    """A run publishes job events up to 'done' and one rows event per dataframe."""
    client.post("/api/programs", json={"name": "parking", "source": PROGRAM}, headers=AUTH)
    with client.websocket_connect(f"/ws?token={TOKEN}") as ws:
        jid = client.post("/api/programs/parking/run", json={}, headers=AUTH).json()["job"]["id"]
        wait_job(client, jid)
        events = []
        while not (events and events[-1]["type"] == "job" and events[-1]["job"]["state"] == "done"):
            events.append(ws.receive_json())
    states = [e["job"]["state"] for e in events if e["type"] == "job"]
    assert states[0] == "queued" and "running" in states and states[-1] == "done"
    rows = {e["dataframe"]: e for e in events if e["type"] == "rows"}
    assert set(rows) == {"cars", "tracks", "parked", "raw", "rates", "priorities"}
    assert (rows["cars"]["rows"], rows["cars"]["new_rows"], rows["cars"]["program"]) == (
        80,
        80,
        "parking",
    )


def test_websocket_with_a_wrong_token_is_closed(client) -> None:  # type: ignore[no-untyped-def]
    """A wrong token closes the socket with code 4401."""
    from starlette.websockets import WebSocketDisconnect

    with (
        pytest.raises(WebSocketDisconnect) as e,
        client.websocket_connect("/ws?token=wrong-token") as ws,
    ):
        ws.receive_json()
    assert e.value.code == 4401


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"id": "../d"}, "expected a drone name"),
        ({"state": ""}, "expected a mission state"),
        ({"lon": 200.0}, "expected lon in"),
        ({"battery_frac": 1.5}, "expected battery_frac in"),
        ({"t": float("nan")}, "expected finite numbers"),
    ],
)
def test_drone_state_is_checked(kwargs: dict, message: str) -> None:  # type: ignore[type-arg]
    """A drone state with a bad name, state, position, battery or time is refused."""
    base = {"id": "d1", "state": "idle", "t": 1.0, "lon": 8.68, "lat": 50.11}
    with pytest.raises(ParamError, match=message):
        DroneState(**{**base, **kwargs})


def test_a_slow_subscriber_loses_the_oldest_events() -> None:
    """Past the queue size the oldest events are dropped, the newest kept."""
    import asyncio
    import concurrent.futures

    from skyquery.server import events

    async def main() -> tuple[int, int]:
        hub = EventHub()
        sub = hub.subscribe()
        for k in range(events.QUEUE_SIZE + 5):
            hub.publish({"type": "rows", "k": k})
        await asyncio.sleep(0.05)
        first = (await sub.get())["k"]
        return first, sub.dropped

    # In a thread of its own: a browser test in this worker may have left Playwright's
    # event loop running in the main thread, where asyncio.run() refuses to start.
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        assert pool.submit(asyncio.run, main()).result() == (5, 5)
