"""A run's outputs in the page: sequences as lines and detections as points on the map, the
exports as downloads equal to the API's files, redraws on new rows, and the token asked for."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from _ui import WAIT_S, LiveServer, Ui

PROGRAM = (
    "cars = ObjectDetection(Video, 'car_model')\n"
    "tracks = ObjectTracking(cars)\n"
    "counts = ToMatrix(tracks, Count, 10)\n"
)
#: The first two dataframe colours (colors.js CATEGORICAL, Okabe-Ito orange and sky blue).
FIRST_RGB, SECOND_RGB = (230, 159, 0), (86, 180, 233)


@pytest.fixture(scope="module")
def outputs(server: LiveServer) -> dict[str, Any]:
    """The program 'outputs' saved and run through the API; its finished job."""
    auth = {"Authorization": f"Bearer {server.token}"}
    with httpx.Client(base_url=server.url, headers=auth, timeout=WAIT_S) as c:
        c.post("/api/programs", json={"name": "outputs", "source": PROGRAM}).raise_for_status()
        r = c.post("/api/programs/outputs/run", json={"models": {"car_model": "groundtruth"}})
        job = r.raise_for_status().json()["job"]
        deadline = time.monotonic() + 60
        while job["state"] not in ("done", "failed", "cancelled"):
            assert time.monotonic() < deadline, job
            time.sleep(0.2)
            job = c.get(f"/api/jobs/{job['id']}").json()["job"]
    assert job["state"] == "done", job
    return job


def rows_of(job: dict[str, Any], name: str) -> int:
    """The number of rows the job says dataframe ``name`` has."""
    return next(d["rows"] for d in job["result"]["dataframes"] if d["name"] == name)


def canvas_colours(ui: Ui) -> list[list[int]]:
    """The distinct colours of the opaque pixels on the map's dataframe canvas."""
    return ui.page.evaluate(
        """() => {
          const c = document.querySelector('.leaflet-overlay-pane canvas');
          if (!c) return [];
          const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
          const seen = new Set();
          for (let k = 0; k < d.length; k += 4) {
            if (d[k + 3] > 100) seen.add(`${d[k]},${d[k + 1]},${d[k + 2]}`);
          }
          return [...seen].map((s) => s.split(',').map(Number));
        }"""
    )


def near(colours: list[list[int]], rgb: tuple[int, int, int], tol: int = 6) -> bool:
    """Whether some colour is within ``tol`` of ``rgb`` in each channel."""
    return any(all(abs(c[k] - rgb[k]) <= tol for k in range(3)) for c in colours)


def test_sequences_as_lines_and_detections_as_points(ui: Ui, outputs: dict[str, Any]) -> None:
    """'tracks' on the map (zoomed to) draws in the first layer colour and 'cars' in the second,
    each listed in the layers control, neither with a heatmap legend; off takes it away."""
    page = ui.page
    ui.open()
    tracks = page.locator("#dataframes li[data-dataframe='outputs/tracks']")
    cars = page.locator("#dataframes li[data-dataframe='outputs/cars']")
    assert f"{rows_of(outputs, 'tracks')} rows" in tracks.inner_text()
    assert tracks.get_attribute("data-type") == "Sequences"
    assert cars.get_attribute("data-type") == "Detections"
    overlays = "document.querySelector('.leaflet-control-layers-overlays').textContent"
    tracks.locator(".on-map").check()
    page.wait_for_function(f"{overlays}.includes('tracks')")
    tracks.locator(".zoom").click()
    page.wait_for_timeout(600)  # the zoom animates; the canvas redraws after it
    assert near(canvas_colours(ui), FIRST_RGB)
    ui.snap("outputs-tracks")
    tracks.locator(".on-map").uncheck()
    page.wait_for_timeout(300)
    assert not near(canvas_colours(ui), FIRST_RGB)
    cars.locator(".on-map").check()
    page.wait_for_function(f"{overlays}.includes('cars')")
    page.wait_for_timeout(300)
    colours = canvas_colours(ui)
    assert near(colours, SECOND_RGB) and not near(colours, FIRST_RGB)
    assert page.locator(".heatmap-panel").count() == 0
    ui.snap("outputs-cars")
    assert ui.unexpected_console_errors() == []


def test_exports_download_the_runs_files(ui: Ui, outputs: dict[str, Any]) -> None:
    """The GeoJSON and CSV links download what the API serves: one feature and one CSV line
    per row of the matrix."""
    page = ui.page
    ui.open()
    row = page.locator("#dataframes li[data-dataframe='outputs/counts']")
    with page.expect_download() as dl:
        row.get_by_text("GeoJSON").click()
    geojson = json.loads(Path(dl.value.path()).read_text(encoding="utf-8"))
    assert dl.value.suggested_filename == "outputs-counts.geojson"
    with page.expect_download() as dl:
        row.get_by_text("CSV").click()
    csv_text = Path(dl.value.path()).read_text(encoding="utf-8")
    assert dl.value.suggested_filename == "outputs-counts.csv"
    base = f"{ui.server.url}/api/dataframes/outputs/counts"
    assert geojson == httpx.get(f"{base}/geojson").json()
    assert csv_text == httpx.get(f"{base}/csv").text
    n = rows_of(outputs, "counts")
    assert len(geojson["features"]) == n
    assert len(csv_text.strip().splitlines()) == n + 1  # the header and one line per row
    assert ui.unexpected_console_errors() == []


def test_new_rows_redraw_a_shown_layer(ui: Ui, outputs: dict[str, Any]) -> None:
    """A 'rows' event for a dataframe on the map makes the page fetch its GeoJSON again."""
    page = ui.page
    ui.open()
    page.locator("#dataframes li[data-dataframe='outputs/counts'] .on-map").check()
    page.wait_for_selector(".heatmap-panel[data-dataframe='outputs/counts']")
    geo = [u for u in ui.requests if u.endswith("/api/dataframes/outputs/counts/geojson")]
    assert len(geo) == 1
    with page.expect_request(lambda r: r.url.endswith("/outputs/counts/geojson")):
        ui.server.hub.publish_rows("outputs", "counts", rows_of(outputs, "counts"), 0, None)
    page.wait_for_selector(".heatmap-panel[data-dataframe='outputs/counts']")
    assert ui.unexpected_console_errors() == []


def test_run_without_token_asks_for_it(ui: Ui, outputs: dict[str, Any]) -> None:
    """Without the token, Run is refused by the server (401) and the page says to paste the
    token that 'skyquery serve' printed; no job is queued."""
    page = ui.page
    jobs_before = len(httpx.get(f"{ui.server.url}/api/jobs").json()["jobs"])
    ui.open()
    page.select_option("#program-select", "outputs")
    page.fill("#models", "car_model=groundtruth")
    page.dispatch_event("#models", "change")
    page.wait_for_selector("#check-status[data-state='valid']")
    page.click("#run")
    notice = page.locator("#notice")
    notice.wait_for()
    assert "Authorization: Bearer" in notice.inner_text()
    assert "paste the token that 'skyquery serve' printed" in notice.inner_text()
    assert page.evaluate("document.activeElement.id") == "token"
    assert len(httpx.get(f"{ui.server.url}/api/jobs").json()["jobs"]) == jobs_before
    # The refused request is a console error of the browser's own; nothing else is.
    assert [e for e in ui.unexpected_console_errors() if "401" not in e] == []


def test_token_from_the_address_signs_in(ui: Ui, outputs: dict[str, Any]) -> None:
    """Opening the address 'skyquery serve' prints (…/#token=TOKEN) fills the token, takes it
    out of the address bar, and lets Save store the program."""
    page = ui.page
    ui.open(f"#token={ui.server.token}")
    assert page.input_value("#token") == ui.server.token
    assert page.evaluate("location.hash") == ""
    page.fill("#program-name", "signed-in")
    ui.set_program("c = ConstRates(cell=20)")
    page.click("#save")
    page.wait_for_function("document.querySelector('#notice').textContent === 'saved signed-in'")
    got = httpx.get(f"{ui.server.url}/api/programs/signed-in").json()["program"]
    assert got["source"] == "c = ConstRates(cell=20)"
    assert ui.unexpected_console_errors() == []
