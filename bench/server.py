"""Claim: the API answers 20 clients, each reading a dataframe page or a tile every second,
with p99 <= 200 ms and no error on 2 cores **while the closed loop runs**; the client count
at which p99 passes 200 ms with the loop running and without it; the UI's first load (< 1 s)
and the editor's check round trip (< 100 ms) with the loop running.

Data (built column-wise, no simulator rendering): a store with F flights over one region,
each a 60 s, 10 fps, 64x48 video (600 frames, all aligned with a homography over a
100 m x 75 m footprint), 60 parked cars and 20 driving ones per frame (48,000 detections per
flight), and a 200 m x 200 m 'roads' layer at 0.5 m. The program ``bench`` (detections,
tracks, parked cars, a count matrix) runs through the API as a job before the load starts.

The server is the real app (:func:`skyquery.server.app.create_app` on uvicorn, one worker)
in its own process, over HTTP on 127.0.0.1, in two phases over the same store:

* **without the loop**: the server alone;
* **with the loop**: the same server hosting the demo's closed loop
  (:class:`skyquery.server.loop_host.LoopHost` with ``skyquery demo``'s defaults: 3 drones
  over MAVLink, 8-minute routes, 125 s hover per cell, a 20x clock, video off; its own
  DuckDB file in the same process, since a store's engine state holds one grid), running
  round after round for the whole phase (the load starts once its first round runs; the
  rounds that ended during the phase are recorded: a round flies, then processes its
  flights, so the load meets both).

Load: N clients in one asyncio process (httpx), each sending one request a second at its
own random phase: half of them a page of 100 rows of a random dataframe (cars, tracks, raw)
at a random offset, half a random tile of the region (zoom 18 to 20, basemap + ortho). The
tiles are rendered once before the load (their cold render times are reported on their own:
a map's first view) and each dataframe read once, so the load measures a warmed server. The
baseline is one client (the unloaded latency); ratios are p99(N) / p99(1). The ramp doubles
N from 20 until p99 passes 200 ms (or the ramp ends). The load generator shares the
machine's cores with the server, as a browser on the same laptop would.

Also timed in each phase: the editor's check round trip (``POST /api/check`` of the
program, 20 times) and the UI's first load in headless Chromium (Debian's, as the browser
tests; a new browser context per load, so nothing is cached): from navigation until the
page says it is ready (its lists in, the map placed).

``--quick``: 3 flights, 5 s per step, a ramp to 160 clients, 3 page loads. Full: 8 flights,
20 s per step, a ramp to 640, 10 page loads. Usage: ``python bench/server.py [--quick]``;
writes bench/results/server.json and server.png.
"""

from __future__ import annotations

import argparse
import asyncio
import io
import math
import random
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import av
import httpx
import numpy as np
import shapely
from PIL import Image
from pyproj import Transformer

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import results_path, target, write_results
from skyquery.align.frames_table import FramesTable
from skyquery.flight.model import Flight, Telemetry
from skyquery.geo.camera import Intrinsics
from skyquery.geo.crs import Region
from skyquery.server.tiles import MERCATOR_HALF_M
from skyquery.store.catalog import Catalog
from skyquery.store.ingest import ingest_flight
from skyquery.store.layers import RegionLayer, put_region_layers

TOKEN = "bench-token-0123456789"
REGION = Region("bench", 8.68, 50.11)
FPS, SECONDS, W_PX, H_PX = 10, 60, 64, 48
N_PARKED, N_MOVING = 60, 20
P99_GOAL_MS = 200.0
PROGRAM = """\
cars = ObjectDetection(Video, 'car_model')
tracks = ObjectTracking(cars)
parked = Merge(Select(tracks, displacement < 3))
raw = ToMatrix(parked, Count, 10)
"""
PAGED = ("cars", "tracks", "raw")
#: The bench's program name (the loop runs its own, ``parking``).
PROGRAM_NAME = "bench"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]  # fmt: skip
#: Records when the page marks itself ready, on the page's own clock (as measure_ui.py).
READY_PROBE = """
new MutationObserver((_, obs) => {
  if (document.body && document.body.dataset.ready === 'true') {
    window.__readyMs = performance.now();
    obs.disconnect();
  }
}).observe(document, { attributes: true, subtree: true, attributeFilter: ['data-ready'] });
"""


def write_video(path: Path) -> Path:
    """A 64x48 H.264 video of FPS * SECONDS frames with a moving gradient."""
    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=FPS)
        s.width, s.height, s.pix_fmt = W_PX, H_PX, "yuv420p"
        xx = np.arange(W_PX)[None, :, None]
        for i in range(FPS * SECONDS):
            img = np.broadcast_to((xx * 3 + i) % 256, (H_PX, W_PX, 3)).astype(np.uint8)
            for p in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                c.mux(p)
        for p in s.encode():
            c.mux(p)
    return path


def build_store(db: Path, video: Path, n_flights: int, seed: int = 0) -> None:
    """The bench's store: flights, aligned frames, detections and a roads layer."""
    rng = np.random.default_rng(seed)
    n = FPS * SECONDS
    spots = np.column_stack([rng.uniform(10, 190, N_PARKED), rng.uniform(10, 190, N_PARKED)])
    with Catalog.open(db) as cat:
        for k in range(n_flights):
            fid, t0 = f"f{k}", 1_700_000_000.0 + 3600.0 * k
            flight = Flight(
                id=fid,
                drone="d1",
                region=REGION,
                camera=Intrinsics.from_fov(W_PX, H_PX, 63.0),
                start_t=t0,
                fps=FPS,
            )
            s = np.arange(SECONDS + 1, dtype=np.float64)
            lat = 50.11 + 1.5e-5 * s
            tel = Telemetry.from_columns(
                t=t0 + s,
                lon=np.full(len(s), 8.6805),
                lat=lat,
                alt_m=np.full(len(s), 80.0),
                yaw_deg=np.zeros(len(s)),
            )
            ingest_flight(cat, flight, tel, video)
            f = np.arange(n)
            t = t0 + f / FPS
            # A lawn-mower sweep: the 100 m x 75 m footprint moves north over the 200 m lot.
            x0 = np.where((f // 150) % 2 == 0, 0.0, 100.0)
            y0 = (f % 150) * (125.0 / 150)
            H = np.zeros((n, 3, 3))
            H[:, 0, 0], H[:, 0, 2] = 100.0 / W_PX, x0
            H[:, 1, 1], H[:, 1, 2] = -75.0 / H_PX, y0 + 75.0
            H[:, 2, 2] = 1.0
            foot = shapely.box(x0, y0, x0 + 100.0, y0 + 75.0)
            cat.put_frames(
                fid, FramesTable(frame_idx=f, t=t, footprint=list(foot), H_img_to_world=H)
            )
            occupied = rng.random(N_PARKED) < 0.7
            px = np.repeat(spots[occupied, 0][None], n, 0) + rng.normal(0, 0.1, (n, occupied.sum()))
            py = np.repeat(spots[occupied, 1][None], n, 0) + rng.normal(0, 0.1, (n, occupied.sum()))
            mx = (np.arange(N_MOVING)[None] * 9.0 + 5.0 * f[:, None] / FPS) % 200.0
            my = np.repeat((np.arange(N_MOVING) * 9.5 + 5.0)[None], n, 0)
            x = np.concatenate([px, mx], 1).ravel()
            y = np.concatenate([py, my], 1).ravel()
            m = len(x)
            per = m // n
            cat.put_detections(
                fid,
                {
                    "frame_idx": np.repeat(f, per),
                    "t": np.repeat(t, per),
                    "cls": np.full(m, "car"),
                    "score": np.ones(m),
                    "xmin_m": x - 2.25,
                    "ymin_m": y - 1.0,
                    "xmax_m": x + 2.25,
                    "ymax_m": y + 1.0,
                    "model": np.full(m, "car_model"),
                },
            )
        mask = np.zeros((400, 400), dtype=np.uint8)
        mask[:, 190:210] = 255
        mask[190:210, :] = 255
        buf = io.BytesIO()
        Image.fromarray(mask, "L").save(buf, format="PNG")
        world = "0.5\n0.0\n0.0\n-0.5\n0.25\n199.75\n"
        with cat.transaction() as cur:
            put_region_layers(cur, REGION.name, [RegionLayer("roads", buf.getvalue(), world)])


def region_tiles(zooms: range) -> list[str]:
    """Every tile path covering the 200 m lot at the given zooms."""
    to3857 = Transformer.from_crs(REGION.crs, "EPSG:3857", always_xy=True)
    ex, ny = to3857.transform([0.0, 200.0], [0.0, 200.0])
    out = []
    for z in zooms:
        side = 2 * MERCATOR_HALF_M / 2**z
        xs = range(
            int((ex[0] + MERCATOR_HALF_M) // side), int((ex[1] + MERCATOR_HALF_M) // side) + 1
        )
        ys = range(
            int((MERCATOR_HALF_M - ny[1]) // side), int((MERCATOR_HALF_M - ny[0]) // side) + 1
        )
        out += [f"/tiles/{z}/{x}/{y}.png" for x in xs for y in ys]
    return out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(db: Path, port: int, loop_dir: Path | None) -> subprocess.Popen[bytes]:
    """This script's ``--child`` server over ``db`` on ``port`` (hosting the loop into
    ``loop_dir`` when given), once it answers."""
    args = [sys.executable, __file__, "--child", str(db), str(port)]
    if loop_dir is not None:
        args += ["--loop", str(loop_dir)]
    proc = subprocess.Popen(args, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=2).raise_for_status()
            return proc
        except httpx.HTTPError:
            time.sleep(0.2)
    proc.kill()
    raise RuntimeError("the server did not start within 120 s")


def child(db: Path, port: int, loop_dir: Path | None) -> None:
    """The server process: the app over ``db`` on uvicorn, with the demo's loop hosted when
    ``loop_dir`` is given, until SIGTERM."""
    import uvicorn

    from skyquery.pipeline.demo import DemoParams
    from skyquery.server.app import create_app
    from skyquery.server.loop_host import LoopHost

    app = create_app(db, token=TOKEN)
    host = None
    if loop_dir is not None:
        # The loop keeps its own store in this process: a store's engine state holds one
        # grid, and the bench's program and the city's differ.
        host = LoopHost(app.state.server, app.state.tiles, loop_dir.parent / "loop.duckdb",
                        loop_dir, DemoParams(rounds=None).loop())  # fmt: skip
        host.start()
    uvicorn.run(app, host="127.0.0.1", port=port, log_level="warning")


def wait_running(base: str, timeout_s: float = 180.0) -> None:
    """Until the loop's drones are known and one of its rounds is running (flying or
    being processed: the loop keeps one running from then on)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        drones = httpx.get(f"{base}/api/drones", timeout=30).json()["drones"]
        jobs = httpx.get(f"{base}/api/jobs", timeout=30).json()["jobs"]
        if drones and any(j["kind"] == "loop" and j["state"] == "running" for j in jobs):
            return
        time.sleep(0.5)
    raise RuntimeError(f"the loop did not start a round within {timeout_s:.0f} s: {jobs[:1]}")


def first_loads_ms(base: str, loads: int) -> list[float]:
    """``loads`` cold loads of the UI in headless Chromium: navigation to ready, ms."""
    from playwright.sync_api import sync_playwright

    out = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            for _ in range(loads):
                ctx = browser.new_context(viewport={"width": 1440, "height": 900})
                page = ctx.new_page()
                page.add_init_script(READY_PROBE)
                # Ready is the page's own mark; the load event also waits for the map's tiles.
                page.goto(base + "/", wait_until="commit", timeout=120_000)
                page.wait_for_function("window.__readyMs !== undefined", timeout=120_000)
                out.append(float(page.evaluate("window.__readyMs")))
                ctx.close()
        finally:
            browser.close()
    return out


async def load(
    base: str, n_clients: int, seconds: float, tiles: list[str], pages: dict[str, int], seed: int
) -> dict[str, Any]:
    """N clients, one request a second each, for ``seconds``; latencies by kind."""
    rng = random.Random(seed)
    lat: dict[str, list[float]] = {"page": [], "tile": []}
    errors: list[str] = []
    limits = httpx.Limits(max_connections=n_clients + 10, max_keepalive_connections=n_clients + 10)
    async with httpx.AsyncClient(base_url=base, timeout=30.0, limits=limits) as client:
        t_start = time.perf_counter() + 0.5

        async def one(k: int) -> None:
            phase = rng.random()
            step = 0
            while True:
                due = t_start + phase + step
                if due > t_start + seconds:
                    return
                await asyncio.sleep(max(0.0, due - time.perf_counter()))
                step += 1
                if rng.random() < 0.5:
                    kind, url = "tile", rng.choice(tiles)
                else:
                    name = rng.choice(PAGED)
                    off = rng.randrange(max(pages[name] - 100, 1))
                    kind, url = (
                        "page",
                        f"/api/dataframes/{PROGRAM_NAME}/{name}/rows?offset={off}&limit=100",
                    )
                t0 = time.perf_counter()
                try:
                    r = await client.get(url)
                    ok = r.status_code == 200
                    await r.aread()
                except httpx.HTTPError as e:
                    ok = False
                    errors.append(f"{url}: {type(e).__name__}")
                lat[kind].append((time.perf_counter() - t0) * 1000.0)
                if not ok and len(errors) < 20:
                    errors.append(url)

        await asyncio.gather(*(one(k) for k in range(n_clients)))
    both = np.asarray(lat["page"] + lat["tile"])
    return {
        "clients": n_clients,
        "requests": len(both),
        "errors": len(errors),
        "error_examples": errors[:5],
        "p50_ms": float(np.percentile(both, 50)),
        "p99_ms": float(np.percentile(both, 99)),
        "page_p99_ms": float(np.percentile(lat["page"], 99)) if lat["page"] else math.nan,
        "tile_p99_ms": float(np.percentile(lat["tile"], 99)) if lat["tile"] else math.nan,
        "throughput_rps": float(len(both) / seconds),
    }


def plot(phases: dict[str, dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    for (label, ph), colour in zip(phases.items(), ("tab:blue", "tab:orange"), strict=False):
        steps = ph["steps"]
        n = [s["clients"] for s in steps]
        ax.plot(n, [s["p99_ms"] for s in steps], "o-", color=colour, label=f"p99, {label}")
        ax.plot(n, [s["p50_ms"] for s in steps], "s--", color=colour, alpha=0.6,
                label=f"p50, {label}")  # fmt: skip
    ax.axhline(P99_GOAL_MS, color="red", lw=1, label="goal: p99 <= 200 ms")
    ax.axvline(20, color="grey", lw=0.8, ls=":")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("clients (1 request / s each)")
    ax.set_ylabel("latency, ms")
    ax.set_title("the SkyQuery server, with and without the closed loop")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_job(base: str) -> tuple[dict[str, int], float]:
    """Save and run the bench's program through the API; its rows and the job's seconds."""
    auth = {"Authorization": f"Bearer {TOKEN}"}
    httpx.post(f"{base}/api/programs", json={"name": PROGRAM_NAME, "source": PROGRAM},
               headers=auth, timeout=30).raise_for_status()  # fmt: skip
    t0 = time.perf_counter()
    job = httpx.post(
        f"{base}/api/programs/{PROGRAM_NAME}/run", json={}, headers=auth, timeout=30
    ).json()["job"]
    while job["state"] not in ("done", "failed", "cancelled"):
        time.sleep(0.5)
        job = httpx.get(f"{base}/api/jobs/{job['id']}", timeout=30).json()["job"]
    if job["state"] != "done":
        raise RuntimeError(f"the run failed: {job['error']}")
    return {d["name"]: d["rows"] for d in job["result"]["dataframes"]}, time.perf_counter() - t0


def phase(
    base: str, tiles: list[str], pages: dict[str, int], step_s: float, ramp: list[int],
    loads: int, loop: bool,
) -> dict[str, Any]:  # fmt: skip
    """One phase's measurements on a running server (see the module docstring)."""
    label = "with the loop" if loop else "without the loop"
    if loop:
        wait_running(base)
    jobs0 = httpx.get(f"{base}/api/jobs", timeout=30).json()["jobs"]
    check_ms = []
    for _ in range(20):  # the editor's check as the user types (issue: < 100 ms)
        t1 = time.perf_counter()
        r = httpx.post(f"{base}/api/check", json={"source": PROGRAM}, timeout=30)
        check_ms.append((time.perf_counter() - t1) * 1000.0)
        if not r.json()["valid"]:
            raise RuntimeError(f"the program does not check: {r.json()['errors']}")
    loads_ms = first_loads_ms(base, loads) if CHROMIUM.is_file() else []
    baseline = asyncio.run(load(base, 1, step_s, tiles, pages, seed=1))
    steps = [baseline]
    knee = None
    for n in ramp:
        s = asyncio.run(load(base, n, step_s, tiles, pages, seed=n))
        steps.append(s)
        print(f"{label}: {n:5d} clients: p50 {s['p50_ms']:7.1f} ms  p99 {s['p99_ms']:7.1f} ms  "
              f"{s['requests']} requests, {s['errors']} errors", flush=True)  # fmt: skip
        if s["p99_ms"] > P99_GOAL_MS:
            knee = n
            break
    for s in steps:
        s["p99_ratio_to_one_client"] = s["p99_ms"] / baseline["p99_ms"]
    jobs1 = httpx.get(f"{base}/api/jobs", timeout=30).json()["jobs"]
    done0 = {j["id"] for j in jobs0 if j["kind"] == "loop" and j["state"] == "done"}
    rounds = [j for j in jobs1 if j["kind"] == "loop" and j["state"] == "done"
              and j["id"] not in done0]  # fmt: skip
    return {
        "loop_running": loop,
        "steps": steps,
        "knee_clients": knee,
        "knee_is_lower_bound": knee is None,
        "check_round_trip_ms": {"p50": float(np.median(check_ms)), "max": float(max(check_ms))},
        "first_load_ms": {
            "p50": float(np.median(loads_ms)),
            "max": float(max(loads_ms)),
            "loads": loads_ms,
        }
        if loads_ms
        else None,
        "loop_rounds_during_phase": len(rounds),
        "loop_errors": [
            j["error"] for j in jobs1 if j["kind"] == "loop" and j["state"] == "failed"
        ],
        "loop_flights_during_phase": sum(
            int((j["result"] or {}).get("flights", 0)) for j in rounds
        ),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 flights, 5 s steps, ramp to 160")
    ap.add_argument("--child", nargs=2, metavar=("DB", "PORT"), help=argparse.SUPPRESS)
    ap.add_argument("--loop", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(Path(args.child[0]), int(args.child[1]), args.loop)
        return 0
    n_flights, step_s, loads = (3, 5.0, 3) if args.quick else (8, 20.0, 10)
    ramp = [20, 40, 80, 160] if args.quick else [20, 40, 80, 160, 320, 640]
    phases: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory(prefix="skyquery-bench-server-") as tmp:
        d = Path(tmp)
        t0 = time.perf_counter()
        build_store(d / "s.duckdb", write_video(d / "video.mp4"), n_flights)
        build_s = time.perf_counter() - t0
        cold: list[float] = []
        pages: dict[str, int] = {}
        run_s = math.nan
        tiles = region_tiles(range(18, 21))
        for loop in (False, True):
            port = free_port()
            base = f"http://127.0.0.1:{port}"
            proc = start_server(d / "s.duckdb", port, d / "loop" if loop else None)
            try:
                if not loop:
                    pages, run_s = run_job(base)
                for url in tiles:  # a map's first view: every tile rendered once
                    t1 = time.perf_counter()
                    httpx.get(base + url, timeout=60).raise_for_status()
                    if not loop:
                        cold.append((time.perf_counter() - t1) * 1000.0)
                for name in PAGED:  # the first read of a dataframe loads its Parquet file
                    httpx.get(
                        f"{base}/api/dataframes/{PROGRAM_NAME}/{name}/rows", timeout=60
                    ).raise_for_status()
                label = "with the loop" if loop else "without the loop"
                phases[label] = phase(base, tiles, pages, step_s, ramp, loads, loop)
            finally:
                proc.terminate()
                proc.wait(timeout=60)
    print(f"\n{'phase':>17} {'clients':>8} {'p50 ms':>8} {'p99 ms':>8} {'page p99':>9} "
          f"{'tile p99':>9} {'x 1 client':>10} {'errors':>7}")  # fmt: skip
    for label, ph in phases.items():
        for s in ph["steps"]:
            print(f"{label:>17} {s['clients']:8d} {s['p50_ms']:8.1f} {s['p99_ms']:8.1f} "
                  f"{s['page_p99_ms']:9.1f} {s['tile_p99_ms']:9.1f} "
                  f"{s['p99_ratio_to_one_client']:10.2f} {s['errors']:7d}")  # fmt: skip
        fl = ph["first_load_ms"]
        print(f"{label}: check round trip median {ph['check_round_trip_ms']['p50']:.1f} ms; "
              f"first load median {fl['p50'] if fl else math.nan:.0f} ms; loop rounds during "
              f"the phase: {ph['loop_rounds_during_phase']}")  # fmt: skip
    print(f"cold tiles ({len(cold)}): p50 {np.percentile(cold, 50):.1f} ms, "
          f"p99 {np.percentile(cold, 99):.1f} ms; store built in {build_s:.1f} s, the run job "
          f"took {run_s:.1f} s")  # fmt: skip
    on, off = phases["with the loop"], phases["without the loop"]
    at20 = next(s for s in on["steps"] if s["clients"] == 20)
    at20_off = next(s for s in off["steps"] if s["clients"] == 20)

    def knee_value(ph: dict[str, Any]) -> int:
        return int(ph["knee_clients"] if ph["knee_clients"] is not None else ramp[-1] * 2)

    targets = [
        target("p99 latency, 20 clients, with the loop running", at20["p99_ms"], P99_GOAL_MS, "ms"),
        target("errors, 20 clients, with the loop running", at20["errors"], 0, "requests", "=="),
        target("p99 latency, 20 clients, without the loop", at20_off["p99_ms"], P99_GOAL_MS, "ms"),
        target(
            "clients at which p99 passes 200 ms, with the loop running",
            knee_value(on),
            20,
            "clients",
            ">=",
        ),
        target(
            "clients at which p99 passes 200 ms, without the loop",
            knee_value(off),
            20,
            "clients",
            ">=",
        ),
        target(
            "program check round trip, median, with the loop running",
            on["check_round_trip_ms"]["p50"],
            100.0,
            "ms",
        ),
    ]
    if on["first_load_ms"] is not None:
        targets.append(target("UI first load (navigation to ready), median, with the loop "
                              "running", on["first_load_ms"]["p50"], 1000.0, "ms"))  # fmt: skip
    png = results_path("server", ".png")
    plot(phases, png)
    write_results(
        "server",
        quick=args.quick,
        targets=targets,
        phases=phases,
        loop={
            "drones": 3,
            "route_minutes": 8.0,
            "dwell_s": 125.0,
            "speedup": 20.0,
            "video": False,
        },
        cold_tiles={
            "count": len(cold),
            "p50_ms": float(np.percentile(cold, 50)),
            "p99_ms": float(np.percentile(cold, 99)),
        },
        data={
            "flights": n_flights,
            "detections": n_flights * FPS * SECONDS * (N_PARKED + N_MOVING),
            "rows": pages,
            "tiles": len(tiles),
            "store_build_s": build_s,
            "run_job_s": run_s,
        },
        step_s=step_s,
        plot=png.name,
    )
    return 0 if all(t["met"] for t in targets) else 1


if __name__ == "__main__":
    sys.exit(main())
