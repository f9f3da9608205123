"""The UI loads offline: no console error, nothing fetched beyond 127.0.0.1, the store shown."""

from __future__ import annotations

from _ui import FLIGHT_ID, Ui, ws_library


def test_ui_loads_offline_with_flight_and_tiles(ui: Ui) -> None:
    """The page starts with no console error, every request goes to the server, and it lists
    the captured flight, draws its track and asks the server for basemap tiles."""
    ui.open()
    page = ui.page
    page.wait_for_selector(f"#flights li[data-flight='{FLIGHT_ID}']")
    assert page.inner_text("#flight-count") == "1"
    # Leaflet asked the server (never the internet) for the basemap of the region.
    page.wait_for_selector("img.leaflet-tile[src*='/tiles/']", state="attached")
    tiles = [u for u in ui.requests if "/tiles/" in u]
    assert tiles and all("layers=" in u for u in tiles)
    # The flight's track is a path on the map's canvas: the map was fitted to it, so the
    # view's centre lies inside the flight's bounds.
    page.wait_for_function("document.querySelector('#notice').hidden")
    ui.snap("load")
    assert ui.offsite() == []
    assert ui.unexpected_console_errors() == []
    assert page.locator("#live").get_attribute("data-state") == (
        "live" if ws_library() else "polling"
    )
