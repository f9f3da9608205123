"""The UI loads offline: no console error, nothing fetched beyond 127.0.0.1, the store shown."""

from __future__ import annotations

import httpx
from _ui import FLIGHT_ID, Ui, ws_library


def test_ui_loads_offline_with_flight_and_tiles(ui: Ui) -> None:
    """The page starts with no console error, every request goes to the server, and it lists
    the captured flight (from the reads inlined in the page, asking the API for none of
    them), draws its track and asks the server for basemap tiles."""
    ui.open()
    page = ui.page
    page.wait_for_selector(f"#flights li[data-flight='{FLIGHT_ID}']")
    assert page.inner_text("#flight-count") == "1"
    # Leaflet asked the server (never the internet) for the basemap of the region.
    page.wait_for_selector("img.leaflet-tile[src*='/tiles/']", state="attached")
    tiles = [u for u in ui.requests if "/tiles/" in u]
    assert tiles and all("layers=" in u for u in tiles)
    # The flight's track is drawn (an SVG path in the overlay pane) inside the map's view.
    page.wait_for_selector("body[data-drawn='true']")
    track = page.locator(".leaflet-overlay-pane svg path").first
    box, view = track.bounding_box(), page.locator("#map").bounding_box()
    assert box is not None and view is not None
    assert view["x"] <= box["x"] and box["x"] + box["width"] <= view["x"] + view["width"]
    assert view["y"] <= box["y"] and box["y"] + box["height"] <= view["y"] + view["height"]
    assert page.locator("#notice").is_hidden()
    ui.snap("load")
    # The first screen's reads came inlined in the page: none was asked of the API, and the
    # page shows what the API answers.
    for path in ("regions", "flights", "programs", "dataframes", "jobs", "drones"):
        assert [u for u in ui.requests if u.endswith(f"/api/{path}")] == [], path
    assert not [u for u in ui.requests if u.endswith("dsl_vocabulary.json")]
    flights = httpx.get(f"{ui.server.url}/api/flights").json()["flights"]
    assert [f["id"] for f in flights] == [FLIGHT_ID]
    assert ui.offsite() == []
    assert ui.unexpected_console_errors() == []
    assert page.locator("#live").get_attribute("data-state") == (
        "live" if ws_library() else "polling"
    )
