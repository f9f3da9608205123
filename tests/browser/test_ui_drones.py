"""Live drones: a drone the fleet reports through the server's event hub moves on the map."""

from __future__ import annotations

import math
import time

import httpx
from _ui import Ui, marker_centre, ws_library


def test_drone_moves_east_and_changes_state(ui: Ui) -> None:
    """Two reports of drone d7, the second 40 m east and returning: the arrow moves right
    (not up or down), points east, the status panel says 'return' with its battery, and a
    click on it shows its mission log."""
    from skyquery.server.events import DroneState

    page = ui.page
    ui.open()
    [region] = httpx.get(f"{ui.server.url}/api/regions").json()["regions"]
    lon0, lat0 = region["anchor_lon"], region["anchor_lat"]
    # 40 m east at this latitude, by the local length of a degree of longitude.
    dlon = 40.0 / (111_320.0 * math.cos(math.radians(lat0)))
    route = [(lon0, lat0), (lon0 + dlon, lat0), (lon0 + dlon, lat0 + 0.0003)]
    hub = ui.server.hub
    hub.publish_drone(
        DroneState(
            id="d7",
            state="waypoints",
            t=time.time(),
            lon=lon0,
            lat=lat0,
            alt_m=50.0,
            yaw_deg=90.0,
            battery_frac=0.9,
            route_lonlat=route,
        )
    )
    page.wait_for_selector(".leaflet-marker-icon[data-drone='d7']")
    page.wait_for_selector("#drones li[data-drone='d7'][data-state='waypoints']")
    x0, y0 = marker_centre(ui, "d7")
    hub.publish_drone(
        DroneState(
            id="d7",
            state="return",
            t=time.time(),
            lon=lon0 + dlon,
            lat=lat0,
            alt_m=50.0,
            yaw_deg=90.0,
            battery_frac=0.42,
            route_lonlat=route,
        )
    )
    page.wait_for_selector("#drones li[data-drone='d7'][data-state='return']")
    page.wait_for_timeout(400)  # the arrow's rotation eases in over 0.3 s
    x1, y1 = marker_centre(ui, "d7")
    assert x1 - x0 > 5 and abs(y1 - y0) < 2, (x0, y0, x1, y1)
    status = page.inner_text("#drones li[data-drone='d7']")
    assert "return" in status and "42 %" in status
    arrow = page.locator(".leaflet-marker-icon[data-drone='d7'] .drone-arrow")
    assert "rotate(90deg)" in (arrow.get_attribute("style") or "")
    # A click on the drone's row shows its mission log, newest first.
    t0 = time.time()
    hub.log_drone("d7", t0, "takeoff", "armed, climbing to 50 m")
    hub.log_drone("d7", t0 + 1, "waypoints", "waypoint 1 of 3 reached")
    page.click("#drones li[data-drone='d7'] .now")
    entries = page.locator("#drones li[data-drone='d7'] .mission-log li")
    entries.first.wait_for()
    texts = entries.all_inner_texts()
    # Our two lines on top of the hub's own lines for the two state changes reported above.
    assert len(texts) == 4, texts
    assert "waypoint 1 of 3 reached" in texts[0] and "armed, climbing to 50 m" in texts[1]
    assert [t.split()[1] for t in texts] == ["waypoints", "takeoff", "return", "waypoints"]
    ui.snap("drone-moved")
    assert page.locator("#live").get_attribute("data-state") == (
        "live" if ws_library() else "polling"
    )
    assert ui.offsite() == []
    assert ui.unexpected_console_errors() == []
