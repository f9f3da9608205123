"""Claim: the simulator renders 1920x1080 nadir frames at >= 30 fps on 2 cores.

A drone flies a straight line at 10 m/s and 60 m over the procedural city (seed 7) while the
renderer draws every frame at 30 fps with agents and sensor effects. Measured side by side
on the same frames:

- ``cold``: the first pass, basemap tiles generated on demand (what a fresh run pays);
- ``warm``: the same frames again with the tiles cached (the steady-state render cost);
- ``no_mosaic_reuse``: a baseline that re-stitches the tile mosaic for every frame;
- ``render+encode seq``: warm rendering plus H.264 encoding (libx264 veryfast) through PyAV,
  one after the other in one thread (the baseline);
- ``render+encode threaded``: the same with encoding in a background thread (what
  ``VideoWriter`` does by default), so rendering overlaps x264;
- ``render+encode threaded superfast``: the same with x264's ``superfast`` preset (larger
  files at the same CRF).

The target is on ``cold`` rendering (the issue's "rendering frames per second"); the encode
figures are information beside it (on 2 cores, x264 and the renderer share the CPU).
Usage: ``python bench/sim.py [--quick]``. Writes bench/results/sim.json and sim.png.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rich.console import Console
from rich.table import Table

from _common import results_path, target, write_results
from skyquery.geo.camera import Pose
from skyquery.sim.agents import Agents, AgentsParams
from skyquery.sim.render import Renderer, VideoWriter, paper_camera
from skyquery.sim.world import World, WorldParams

FPS = 30.0


def _poses(n: int) -> list[Pose]:
    return [Pose(-150.0 + 10.0 * k / FPS, -5.0, 60.0, 0.0) for k in range(n)]


def _run(r: Renderer, agents: Agents, poses: list[Pose], reuse: bool = True) -> list[float]:
    times = []
    for k, p in enumerate(poses):
        if not reuse:
            r._mosaic_key = (-1, 0, 0, -1, -1)
        t0 = time.perf_counter()
        r.render(p, agents.states(agents.start_t + k / FPS), k / FPS, k)
        times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="Fewer frames (under two minutes).")
    args = ap.parse_args()
    n = 150 if args.quick else 900
    world = World(WorldParams(seed=7))
    agents = Agents(world.plan, AgentsParams(seed=7), 1715695200.0, n / FPS + 1)
    poses = _poses(n)
    r = Renderer(world, paper_camera())
    cold = _run(r, agents, poses)
    warm = _run(r, agents, poses)
    base = _run(r, agents, poses[: max(n // 3, 30)], reuse=False)
    enc: dict[str, tuple[float, float]] = {}
    for name, threaded, preset in (
        ("render+encode seq", False, "veryfast"),
        ("render+encode threaded", True, "veryfast"),
        ("render+encode threaded superfast", True, "superfast"),
    ):
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "bench.mp4"
            vw = VideoWriter(out, 1920, 1080, FPS, preset=preset, threaded=threaded)
            t0 = time.perf_counter()
            for k, p in enumerate(poses):
                vw.write(r.render(p, agents.states(agents.start_t + k / FPS), k / FPS, k))
            vw.close()
            enc[name] = (time.perf_counter() - t0, out.stat().st_size / 1e6)
    frame = r.render(poses[n // 2], agents.states(agents.start_t + n / 2 / FPS)).copy()

    fps = {
        "cold": n / sum(cold),
        "warm": n / sum(warm),
        "no_mosaic_reuse": len(base) / sum(base),
        **{k: n / v[0] for k, v in enc.items()},
    }
    med_ms = {
        "cold": 1000 * statistics.median(cold),
        "warm": 1000 * statistics.median(warm),
        "no_mosaic_reuse": 1000 * statistics.median(base),
        **{k: 1000 * v[0] / n for k, v in enc.items()},
    }
    table = Table(title=f"sim render, 1920x1080, {n} frames at 10 m/s, 60 m")
    for c in ("mode", "fps", "median ms/frame", "video MB"):
        table.add_column(c)
    for k in fps:
        mb = f"{enc[k][1]:.1f}" if k in enc else ""
        table.add_row(k, f"{fps[k]:.1f}", f"{med_ms[k]:.1f}", mb)
    Console().print(table)
    print(f"warm / no-mosaic-reuse speed-up: {fps['warm'] / fps['no_mosaic_reuse']:.2f}x")
    seq, thr = fps["render+encode seq"], fps["render+encode threaded"]
    print(f"threaded / sequential encode speed-up: {thr / seq:.2f}x (mean ms for encode rows)")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(13, 4.5))
    ax[0].plot(np.array(cold) * 1000, lw=0.8, label="cold (tiles on demand)")
    ax[0].plot(np.array(warm) * 1000, lw=0.8, label="warm (tiles cached)")
    ax[0].axhline(1000 / 30, color="k", ls="--", lw=0.8, label="30 fps")
    ax[0].set_xlabel("frame")
    ax[0].set_ylabel("ms per frame")
    ax[0].set_yscale("log")
    ax[0].legend()
    ax[1].imshow(frame)
    ax[1].set_title("a rendered frame (60 m, 63 deg)")
    ax[1].axis("off")
    fig.tight_layout()
    fig.savefig(results_path("sim", ".png"), dpi=110)

    out = write_results(
        "sim",
        quick=args.quick,
        targets=[target("render fps at 1920x1080 (cold tiles)", fps["cold"], 30.0, "fps", ">=")],
        fps=fps,
        median_ms=med_ms,
        frames=n,
        video_mb={k: v[1] for k, v in enc.items()},
        encode_note="render+encode rows are information; the target is render fps",
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
