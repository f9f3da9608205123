"""Claim: the API answers 20 clients, each reading a dataframe page or a tile every second,
with p99 <= 200 ms and no error on 2 cores; and the client count at which p99 passes 200 ms.

The closed loop (issue 19) does not exist yet, so this measures the server **without the
loop**; the "with the loop running" half of the issue's target is left for when it lands.

Data (built column-wise, no simulator rendering): a store with F flights over one region,
each a 60 s, 10 fps, 64x48 video (600 frames, all aligned with a homography over a
100 m x 75 m footprint), 60 parked cars and 20 driving ones per frame (48,000 detections per
flight), and a 200 m x 200 m 'roads' layer at 0.5 m. The server is the real one:
``skyquery serve`` in its own process (uvicorn, one worker), over HTTP on 127.0.0.1. The
parking program runs through the API as a job before the load starts.

Load: N clients in one asyncio process (httpx), each sending one request a second at its
own random phase: half of them a page of 100 rows of a random dataframe (cars, tracks, raw)
at a random offset, half a random tile of the region (zoom 18 to 20, basemap + ortho). The
tiles are rendered once before the load (their cold render times are reported on their own:
a map's first view) and each dataframe read once, so the load measures a warmed server. The
baseline is one client (the unloaded latency); ratios are p99(N) / p99(1). The ramp doubles
N from 20 until p99 passes 200 ms (or the ramp ends). The load generator shares the
machine's cores with the server, as a browser on the same laptop would.

Also timed: the editor's check round trip (``POST /api/check`` of the parking program, 20
times, unloaded; the issue's UI target is under 100 ms).

``--quick``: 3 flights, 5 s per step, a ramp to 160 clients. Full: 8 flights, 20 s per
step, a ramp to 640. Usage: ``python bench/server.py [--quick]``; writes
bench/results/server.json and server.png.
"""

from __future__ import annotations

import argparse
import asyncio
import io
import math
import os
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


def start_server(db: Path, port: int) -> subprocess.Popen[bytes]:
    env = {**os.environ, "SKYQUERY_TOKEN": TOKEN}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "skyquery.cli.app",
            "serve",
            "--store",
            str(db),
            "--port",
            str(port),
        ],
        env=env,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=2).raise_for_status()
            return proc
        except httpx.HTTPError:
            time.sleep(0.2)
    proc.kill()
    raise RuntimeError("the server did not start within 60 s")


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
                        f"/api/dataframes/parking/{name}/rows?offset={off}&limit=100",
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


def plot(steps: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [s["clients"] for s in steps]
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.plot(n, [s["p99_ms"] for s in steps], "o-", label="p99 (pages + tiles)")
    ax.plot(n, [s["p50_ms"] for s in steps], "s--", label="p50")
    ax.axhline(P99_GOAL_MS, color="red", lw=1, label="goal: p99 <= 200 ms")
    ax.axvline(20, color="grey", lw=0.8, ls=":")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("clients (1 request / s each)")
    ax.set_ylabel("latency, ms")
    ax.set_title("skyquery serve, without the loop")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 flights, 5 s steps, ramp to 160")
    args = ap.parse_args()
    n_flights, step_s = (3, 5.0) if args.quick else (8, 20.0)
    ramp = [20, 40, 80, 160] if args.quick else [20, 40, 80, 160, 320, 640]
    with tempfile.TemporaryDirectory(prefix="skyquery-bench-server-") as tmp:
        d = Path(tmp)
        t0 = time.perf_counter()
        build_store(d / "s.duckdb", write_video(d / "video.mp4"), n_flights)
        build_s = time.perf_counter() - t0
        port = free_port()
        base = f"http://127.0.0.1:{port}"
        proc = start_server(d / "s.duckdb", port)
        try:
            auth = {"Authorization": f"Bearer {TOKEN}"}
            httpx.post(
                f"{base}/api/programs",
                json={"name": "parking", "source": PROGRAM},
                headers=auth,
                timeout=30,
            ).raise_for_status()
            t0 = time.perf_counter()
            job = httpx.post(
                f"{base}/api/programs/parking/run", json={}, headers=auth, timeout=30
            ).json()["job"]
            while job["state"] not in ("done", "failed", "cancelled"):
                time.sleep(0.5)
                job = httpx.get(f"{base}/api/jobs/{job['id']}", timeout=30).json()["job"]
            run_s = time.perf_counter() - t0
            if job["state"] != "done":
                raise RuntimeError(f"the run failed: {job['error']}")
            pages = {d_["name"]: d_["rows"] for d_ in job["result"]["dataframes"]}
            tiles = region_tiles(range(18, 21))
            cold = []
            for url in tiles:
                t1 = time.perf_counter()
                httpx.get(base + url, timeout=60).raise_for_status()
                cold.append((time.perf_counter() - t1) * 1000.0)
            check_ms = []
            for _ in range(20):  # the editor's check as the user types (issue: < 100 ms)
                t1 = time.perf_counter()
                r = httpx.post(f"{base}/api/check", json={"source": PROGRAM}, timeout=30)
                check_ms.append((time.perf_counter() - t1) * 1000.0)
                if not r.json()["valid"]:
                    raise RuntimeError(f"the program does not check: {r.json()['errors']}")
            for name in PAGED:  # the first read of a dataframe loads its Parquet file
                httpx.get(
                    f"{base}/api/dataframes/parking/{name}/rows", timeout=60
                ).raise_for_status()
            baseline = asyncio.run(load(base, 1, step_s, tiles, pages, seed=1))
            steps = [baseline]
            knee = None
            for n in ramp:
                s = asyncio.run(load(base, n, step_s, tiles, pages, seed=n))
                steps.append(s)
                print(
                    f"{n:5d} clients: p50 {s['p50_ms']:7.1f} ms  p99 {s['p99_ms']:7.1f} ms  "
                    f"{s['requests']} requests, {s['errors']} errors",
                    flush=True,
                )
                if s["p99_ms"] > P99_GOAL_MS:
                    knee = n
                    break
        finally:
            proc.terminate()
            proc.wait(timeout=30)
    at20 = next(s for s in steps if s["clients"] == 20)
    for s in steps:
        s["p99_ratio_to_one_client"] = s["p99_ms"] / baseline["p99_ms"]
    print(
        f"\n{'clients':>8} {'p50 ms':>8} {'p99 ms':>8} {'page p99':>9} {'tile p99':>9} "
        f"{'x 1 client':>10} {'errors':>7}"
    )
    for s in steps:
        print(
            f"{s['clients']:8d} {s['p50_ms']:8.1f} {s['p99_ms']:8.1f} {s['page_p99_ms']:9.1f} "
            f"{s['tile_p99_ms']:9.1f} {s['p99_ratio_to_one_client']:10.2f} {s['errors']:7d}"
        )
    print(
        f"cold tiles ({len(cold)}): p50 {np.percentile(cold, 50):.1f} ms, "
        f"p99 {np.percentile(cold, 99):.1f} ms; "
        f"store built in {build_s:.1f} s, the run job took {run_s:.1f} s; "
        f"check round trip median {np.median(check_ms):.1f} ms"
    )
    knee_value = knee if knee is not None else ramp[-1] * 2
    targets = [
        target("p99 latency, 20 clients (without the loop)", at20["p99_ms"], P99_GOAL_MS, "ms"),
        target("errors, 20 clients", at20["errors"], 0, "requests", "=="),
        target(
            "clients at which p99 passes 200 ms (without the loop)", knee_value, 20, "clients", ">="
        ),
        target("program check round trip, median", float(np.median(check_ms)), 100.0, "ms"),
    ]
    png = results_path("server", ".png")
    plot(steps, png)
    write_results(
        "server",
        quick=args.quick,
        targets=targets,
        loop_running=False,
        note="the closed loop (issue 19) does not exist yet: measured without it",
        knee_clients=knee,
        knee_is_lower_bound=knee is None,
        steps=steps,
        check_round_trip_ms={"p50": float(np.median(check_ms)), "max": float(max(check_ms))},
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
