"""Live drones: a drone the fleet reports through the server's event hub moves on the map."""

from __future__ import annotations

import math
import time

import httpx
from _ui import Ui, ws_library


def marker_centre(ui: Ui, drone_id: str) -> tuple[float, float]:
    """The screen position (px) of the drone's arrow."""
    box = ui.page.locator(f".leaflet-marker-icon[data-drone='{drone_id}']").bounding_box()
    assert box is not None
    return box["x"] + box["width"] / 2, box["y"] + box["height"] / 2


def test_drone_moves_east_and_changes_state(ui: Ui) -> None:
    """Two reports of drone d7, the second 40 m east and returning: the arrow moves right
    (not up or down), points east, and the status panel says 'return' with its battery."""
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
    ui.snap("drone-moved")
    assert page.locator("#live").get_attribute("data-state") == (
        "live" if ws_library() else "polling"
    )
    assert ui.offsite() == []
    assert ui.unexpected_console_errors() == []
