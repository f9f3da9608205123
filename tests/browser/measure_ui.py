"""Measure the web UI's first load and a program check round trip, in headless Chromium.

Not a test (timings on a shared machine are not pass/fail): a script that builds the same
world as the browser tests (one simulated flight in a fresh store, the real server on a free
port of 127.0.0.1) and prints, for ``--loads`` cold loads (a new browser context each, so
nothing is cached) and ``--checks`` checks of ``examples/programs/parking.sky``:

* the first load: from navigation start until the page says it is ready (every initial
  REST read answered and shown, the map placed over the region), until the flights' tracks
  and footprints are drawn too, and the browser's own load event;
* the check round trip: ``POST /api/check`` sent from the page until its JSON is parsed, and
  from the last keystroke until the error is shown (this adds the editor's 250 ms typing
  pause, which is by design).

Run it with::

    .venv/bin/python tests/browser/measure_ui.py [--loads 5] [--checks 30]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _ui import CHROMIUM, CHROMIUM_ARGS, ROOT, capture_flight, serve

#: Records when the page marks itself ready (its lists in) and drawn (the flights' tracks and
#: footprints on the map too), on the page's own clock.
READY_PROBE = """
new MutationObserver((_, obs) => {
  const d = document.body ? document.body.dataset : {};
  if (d.ready === 'true' && window.__readyMs === undefined) window.__readyMs = performance.now();
  if (d.drawn === 'true' && window.__drawnMs === undefined) {
    window.__drawnMs = performance.now();
    obs.disconnect();
  }
}).observe(document, { attributes: true, subtree: true,
                       attributeFilter: ['data-ready', 'data-drawn'] });
"""

CHECK_JS = """async ([source, n]) => {
  const out = [];
  for (let k = 0; k < n; k += 1) {
    const t0 = performance.now();
    const r = await fetch('/api/check', { method: 'POST',
      headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify({ source, name: 'parking', models: { car_model: 'groundtruth' } }) });
    const body = await r.json();
    if (!body.ok) throw new Error(body.error);
    out.push(performance.now() - t0);
  }
  return out;
}"""


def _summary(label: str, ms: list[float]) -> str:
    ms = sorted(ms)
    p95 = ms[min(len(ms) - 1, round(0.95 * (len(ms) - 1)))]
    return (
        f"{label:<40} median {statistics.median(ms):7.1f} ms   p95 {p95:7.1f} ms   "
        f"max {ms[-1]:7.1f} ms   (n={len(ms)})"
    )


def main() -> None:
    """Build the world, measure, print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loads", type=int, default=5, help="cold loads of the page (>= 1)")
    ap.add_argument("--checks", type=int, default=30, help="check round trips (>= 1)")
    args = ap.parse_args()
    if args.loads < 1 or args.checks < 1:
        sys.exit(f"expected --loads and --checks >= 1, got {args.loads} and {args.checks}")
    if not CHROMIUM.is_file():
        sys.exit(f"expected Debian's chromium at {CHROMIUM}, found none")
    from playwright.sync_api import sync_playwright

    parking = (ROOT / "examples" / "programs" / "parking.sky").read_text(encoding="utf-8")
    with tempfile.TemporaryDirectory() as tmp:
        store, flight_dir = capture_flight(Path(tmp))
        with serve(store, flight_dir) as live, sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
            ready_ms, drawn_ms, load_ms, wall_ms = [], [], [], []
            for _ in range(args.loads):
                ctx = browser.new_context(viewport={"width": 1440, "height": 900})
                page = ctx.new_page()
                page.add_init_script(READY_PROBE)
                t0 = time.perf_counter()
                page.goto(live.url + "/")
                page.wait_for_function("window.__readyMs !== undefined")
                wall_ms.append(1000 * (time.perf_counter() - t0))
                ready_ms.append(page.evaluate("window.__readyMs"))
                page.wait_for_function("window.__drawnMs !== undefined")
                drawn_ms.append(page.evaluate("window.__drawnMs"))
                load_ms.append(
                    page.evaluate("performance.getEntriesByType('navigation')[0].loadEventEnd")
                )
                ctx.close()
            ctx = browser.new_context()
            page = ctx.new_page()
            page.goto(live.url + "/")
            page.wait_for_selector("body[data-ready='true']")
            page.evaluate(CHECK_JS, [parking, 3])  # warm the server's planner
            check_ms = page.evaluate(CHECK_JS, [parking, args.checks])
            typed_ms = []
            area = page.locator("#source")
            for k in range(min(args.checks, 10)):
                area.fill(f"x{k} = ObjectTrackng(cars)")
                page.wait_for_selector("#check-errors li .where")
                t0 = time.perf_counter()
                area.press("End")
                area.press("Backspace")
                area.press_sequentially(")")
                page.wait_for_function(
                    "document.querySelector('#check-status').dataset.state === 'invalid'"
                )
                typed_ms.append(1000 * (time.perf_counter() - t0))
            ctx.close()
            browser.close()
    print(f"web UI timings, headless Chromium against 127.0.0.1 ({flight_dir.name})")
    print(_summary("first load: ready (lists in, map placed)", ready_ms))
    print(_summary("first load: flights drawn on the map", drawn_ms))
    print(_summary("first load: browser load event", load_ms))
    print(_summary("first load: goto to ready (wall)", wall_ms))
    print(_summary("check round trip (POST /api/check)", check_ms))
    print(_summary("keystroke to error shown (incl. 250 ms)", typed_ms))


if __name__ == "__main__":
    main()
