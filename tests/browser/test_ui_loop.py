"""Watch a drone move while the real closed loop runs behind the server (no replayed events).

The loop (:data:`conftest.LOOP`: one simulated drone over MAVLink, two rounds of a 30 s
route, video off) is started once the page is open; the page must show the drone leave its
pad and fly, each round as a job, the landed flights, the program's dataframes with the
rows the loop wrote, a matrix of them on the map, and still check a program as it is typed.
"""

from __future__ import annotations

import json
import math
import time
from typing import Any

import pyarrow.parquet as pq
from _ui import WAIT_S, Ui, marker_centre, ws_library

#: The longest the two rounds may take on a loaded machine, seconds.
LOOP_WAIT_S = 240.0


def wait_moved(ui: Ui, drone_id: str, start: tuple[float, float], px: float) -> float:
    """Wait until the drone's marker is ``px`` pixels from ``start``; the distance."""
    deadline = time.monotonic() + 60.0
    while True:
        x, y = marker_centre(ui, drone_id)
        moved = math.hypot(x - start[0], y - start[1])
        if moved >= px:
            return moved
        if time.monotonic() > deadline:
            raise AssertionError(f"drone {drone_id} moved {moved:.1f} px in 60 s, not {px}")
        ui.page.wait_for_timeout(200)


def test_watch_a_drone_move_while_the_loop_runs(loop_ui: tuple[Ui, Any]) -> None:
    """The loop's drone appears on its pad, takes off and flies its route on the map (its
    arrow moves more than 40 px, its state in the status panel goes through survey); each
    round is a loop job; the landed flights, the program's dataframes with the loop's row
    counts and a heatmap of its matrix show up; a typo still gets its line:col error."""
    ui, host = loop_ui
    page = ui.page
    ui.open()
    ui.sign_in()
    assert page.inner_text("#flight-count") == "0"
    page.wait_for_selector("img.leaflet-tile[src*='/tiles/']", state="attached")
    host.start()

    page.wait_for_selector(".leaflet-marker-icon[data-drone='d1']", timeout=60_000)
    start = marker_centre(ui, "d1")
    page.wait_for_selector("#drones li[data-drone='d1'][data-state='survey']", timeout=60_000)
    page.wait_for_selector("#jobs li.job[data-state='running']")
    assert "drones landed" in page.inner_text("#jobs li.job[data-state='running']")
    assert page.locator("#jobs li.job .cancel").count() == 0
    moved = wait_moved(ui, "d1", start, 40.0)
    ui.snap("loop-drones")

    # Round 1 landed and was processed: its flight, then its rows, on the page.
    page.wait_for_selector("#jobs li.job[data-state='done']", timeout=LOOP_WAIT_S * 1000)
    page.wait_for_selector("#flights li[data-flight]", timeout=WAIT_S * 1000)
    row = page.locator("#dataframes li[data-dataframe='parking/priorities']")
    row.wait_for()
    row.locator(".on-map").check()
    panel = page.locator(".heatmap-panel[data-dataframe='parking/priorities']")
    panel.wait_for()
    page.wait_for_function("document.querySelector('.leaflet-overlay-pane canvas') !== null")
    ui.snap("loop-matrix")

    # The editor still checks as the user types, with the loop running.
    page.fill("#models", "car_model=groundtruth")
    ui.set_program("cars = ObjectDetection(Video, 'car_model')\nt = ObjectTrackng(cars)")
    page.wait_for_function(
        "document.querySelector('#check-errors li .where')?.textContent === '2:5'"
    )
    assert "ObjectTracking" in page.inner_text("#check-errors li")
    ui.snap("loop-editor-error")

    assert host.wait(timeout_s=LOOP_WAIT_S), "the loop did not finish its two rounds"
    assert host.error is None and host.summary.failed_missions == []
    out = host.out
    flights = json.loads((out / "loop.json").read_text())["flights"]
    assert len(flights) == 2
    for rel in flights:
        page.wait_for_selector(f"#flights li[data-flight='{rel.rsplit('/', 1)[-1]}']")
    page.wait_for_function("document.querySelector('#flight-count').textContent === '2'")
    n_raw = pq.read_metadata(out / "outputs" / "raw.parquet").num_rows
    page.wait_for_function(
        "document.querySelector(\"#dataframes li[data-dataframe='parking/raw']\")"
        f".innerText.includes('{n_raw} rows')"
    )
    assert page.locator("#jobs li.job[data-state='done']").count() == 2
    assert page.locator("#drones li[data-drone='d1']").get_attribute("data-state") == "idle"
    assert moved >= 40.0
    assert page.locator("#live").get_attribute("data-state") == (
        "live" if ws_library() else "polling"
    )
    assert ui.offsite() == []
    assert ui.unexpected_console_errors() == []
