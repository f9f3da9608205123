"""The paper's workflow in the page: type a program, see its error at line:col, fix it, run it
on the captured flight, and see its matrix on the map with a legend and a time slider."""

from __future__ import annotations

import re
import shutil
from typing import Any

import pyarrow.parquet as pq
import pytest
from _ui import Ui, utc_label, value_label

#: The program with a typo on line 2 (an operator misspelt at column 10).
TYPO = (
    "cars = ObjectDetection(Video, 'car_model')\n"
    "tracks = ObjectTrackng(cars)\n"
    "counts = ToMatrix(tracks, Count, 10)"
)
FIXED = TYPO.replace("ObjectTrackng", "ObjectTracking")
#: Viridis's two ends (colors.js): the lowest and highest cells of a heatmap.
LOW_RGB = (68, 1, 84)
HIGH_RGB = (253, 231, 37)


@pytest.fixture(scope="module")
def expected(server: Any, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The counts matrix of FIXED, from ``skyquery run --store`` on another copy of the store:
    the answer the page must show (same engine, same flight, no server in between)."""
    from skyquery.cli.app import main

    d = tmp_path_factory.mktemp("expected")
    shutil.copy(server.store.parent / "project.duckdb", d / "p.duckdb")
    (d / "p.sky").write_text(FIXED + "\n", encoding="utf-8")
    args = ["run", str(d / "p.sky"), "--store", str(d / "p.duckdb"), "--model",
            "car_model=groundtruth", "--out", str(d / "out")]  # fmt: skip
    assert main(args) == 0
    t = pq.read_table(d / "out" / "counts.parquet").to_pydict()
    return {
        "rows": len(t["value"]),
        "min": min(t["value"]),
        "max": max(t["value"]),
        "times": sorted(set(t["t"])),
    }


def canvas_colours(ui: Ui) -> list[list[int]]:
    """The distinct opaque colours on the map's dataframe canvas, as [r, g, b, a]."""
    return ui.page.evaluate(
        """() => {
          const c = document.querySelector('.leaflet-overlay-pane canvas');
          if (!c) return [];
          const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
          const seen = new Map();
          for (let k = 0; k < d.length; k += 4) {
            if (d[k + 3] < 100) continue;
            const key = `${d[k]},${d[k + 1]},${d[k + 2]},${d[k + 3]}`;
            seen.set(key, (seen.get(key) || 0) + 1);
          }
          return [...seen.keys()].map((s) => s.split(',').map(Number));
        }"""
    )


def near(colours: list[list[int]], rgb: tuple[int, int, int], tol: int = 4) -> bool:
    """Whether some colour is within ``tol`` of ``rgb`` in each channel."""
    return any(all(abs(c[k] - rgb[k]) <= tol for k in range(3)) for c in colours)


def test_typo_error_then_fixed_program_runs_into_a_heatmap(
    ui: Ui, expected: dict[str, Any]
) -> None:
    """A misspelt operator shows '2:10' with the hint inline; the fixed program checks, runs
    on the captured flight, and its matrix appears on the map with the run's legend, drawn in
    the legend's colours, with a slider back to the matrix's first time."""
    page = ui.page
    ui.open()
    ui.sign_in()
    page.fill("#program-name", "density")
    page.fill("#models", "car_model=groundtruth")
    ui.set_program(TYPO)

    # The check of the whole typed text (not of a prefix checked during a pause in typing).
    page.wait_for_function(
        "document.querySelector('#check-status').dataset.state === 'invalid'"
        " && document.querySelector('#check-errors li .where')?.textContent === '2:10'"
    )
    where = page.locator("#check-errors li .where")
    assert where.count() == 1
    item = page.inner_text("#check-errors li")
    assert "unknown operator 'ObjectTrackng'" in item and "ObjectTracking" in item
    assert page.inner_text("mark.dsl-error") == "ObjectTrackng"
    assert page.inner_text(".gutter .bad") == "2"
    assert page.is_disabled("#run")
    ui.snap("program-typo")

    ui.set_program(FIXED)
    page.wait_for_selector("#check-status[data-state='valid']")
    assert page.locator("#check-errors li").count() == 0
    assert page.locator("mark.dsl-error").count() == 0
    assert "counts (Matrix)" in page.inner_text("#check-status")

    page.click("#run")
    panel = page.locator(".heatmap-panel[data-dataframe='density/counts']")
    panel.wait_for(timeout=60_000)
    assert panel.locator(".min").inner_text() == value_label(expected["min"])
    assert panel.locator(".max").inner_text() == value_label(expected["max"])
    assert panel.locator("output").inner_text() == utc_label(expected["times"][-1])
    row = page.locator("#dataframes li[data-dataframe='density/counts']")
    assert f"{expected['rows']} rows" in row.inner_text()
    assert row.locator(".on-map").is_checked()
    assert "counts" in page.inner_text(".leaflet-control-layers-overlays")
    page.wait_for_selector("#jobs li[data-state='done']")
    # The notice counts the flights as the CLI does: new ones, and all it ran over.
    notice = page.inner_text("#notice")
    assert re.fullmatch(r"density: ran on [01] new flights? \(1 in all\)", notice), notice
    # The cells are drawn: the lowest and the highest value's colours are on the canvas.
    page.wait_for_function("document.querySelector('.leaflet-overlay-pane canvas') !== null")
    colours = canvas_colours(ui)
    assert near(colours, HIGH_RGB) and near(colours, LOW_RGB), colours[:20]
    ui.snap("program-heatmap")
    # The slider moves the map back to the first observation; the legend keeps its range.
    slider = panel.locator("input[type='range']")
    assert int(slider.get_attribute("max") or "0") == len(expected["times"]) - 1
    slider.fill("0")
    assert panel.locator("output").inner_text() == utc_label(expected["times"][0])
    assert panel.locator(".max").inner_text() == value_label(expected["max"])
    assert ui.offsite() == []
    assert ui.unexpected_console_errors() == []
