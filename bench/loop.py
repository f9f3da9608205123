"""Claim: the closed loop (priorities → routes → 3 drones over MAVLink → process) runs
unattended at >= 20x real time with video off, and reports how fast it runs with video on.

Each run is ``skyquery loop`` in process (:func:`skyquery.pipeline.loop.run_loop`): 3
simulated drones over the simulated city (world seed 0) running ``parking.sky``, a fresh
store and folder. With video off, detections are the simulator's true objects with noise
(every flight still flown over MAVLink); with video on, each flight's 960 x 540 video is
rendered at 5 fps on landing and goes through ingest, the fast alignment and a registered
car detector (the classical background-subtraction baseline here: no training, the cost
per frame of a detector without the network's) before the program's update.

The vehicles' clock runs at the speed-up whatever the loop does, so simulated seconds per
wall second equal the speed-up as long as the loop keeps up; what the speed-up costs is
failed missions (a controller that cannot answer its vehicle in time) and drones idle on
their pads while the flights are processed. So each run reports: simulated seconds per
wall second, missions flown and failed, and the share of wall time spent flying (the rest
is processing, with the drones charging on their pads). A run "holds" a speed-up when no
mission failed.

Targets: video off, the highest speed-up held >= 20x; video on, the highest held >= 1x
(the issue's 1x on 2 cores; reported with the speed-ups tried).

Usage: ``python bench/loop.py [--quick]`` (``--quick``: 2 rounds of 60 s routes per
speed-up; the full run: 3 rounds of 180 s routes at 20x and 40x with video off, one
round at 2x and 4x with video on). Writes bench/results/loop.json and
loop.png.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rich.console import Console
from rich.table import Table

from _common import results_path, target, write_results
from skyquery.pipeline.loop import LoopParams, run_loop


def bg_model_store(store: Path, root: Path) -> None:
    """Register the background-subtraction car detector as ``car_model`` in ``store``."""
    from skyquery.detect.baselines import background_model
    from skyquery.store import Catalog
    from skyquery.store.models import register_model

    model = background_model(root / "bg-car", "car", (4.5, 1.9), 0.3)
    with Catalog.open(store) as cat:
        register_model(cat, "car_model", model, "car")


def one_run(video: bool, speedup: float, rounds: int, route_s: float) -> dict[str, Any]:
    """One loop, in a fresh folder; its figures."""
    with tempfile.TemporaryDirectory(prefix="bench-loop-") as tmp:
        root = Path(tmp)
        store = root / "s.duckdb"
        models = {"car_model": "groundtruth"}
        if video:
            bg_model_store(store, root)
            models = {"car_model": "car_model"}
        p = LoopParams(drones=3, rounds=rounds, speedup=speedup, video=video, models=models,
                       max_route_s=route_s, fps=5.0, video_scale=0.5)  # fmt: skip
        t0 = time.monotonic()
        s = run_loop(store, root / "loop", p)
        wall = time.monotonic() - t0
        st = json.loads((root / "loop" / "loop.json").read_text())
    fly = sum(r.get("fly_wall_s", 0.0) for r in st["rounds"])
    return {
        "video": video,
        "speedup": speedup,
        "rounds": s.rounds,
        "flights": s.flights,
        "frames": s.frames,
        "detections": s.detections,
        "failed": s.failed_missions,
        "sim_s": s.sim_s,
        "wall_s": wall,
        "sim_per_wall": s.sim_s / wall,
        "fly_share": fly / wall if wall > 0 else 0.0,
        "held": not s.failed_missions and s.flights >= 3 * s.rounds,
    }


def plot(runs: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.8))
    labels = [f"{'video' if r['video'] else 'no video'}\n{r['speedup']:g}x" for r in runs]
    colours = ["tab:green" if r["held"] else "tab:red" for r in runs]
    ax.bar(range(len(runs)), [r["sim_per_wall"] for r in runs], color=colours)
    ax.axhline(20.0, color="k", ls="--", lw=1, label="target, video off (20x)")
    ax.axhline(1.0, color="grey", ls=":", lw=1, label="real time")
    ax.set_xticks(range(len(runs)), labels)
    ax.set_ylabel("simulated s per wall s")
    ax.set_title("Closed loop, 3 drones (green: no mission failed)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 short rounds per speed-up")
    args = ap.parse_args()
    rounds, route_s = (2, 60.0) if args.quick else (3, 180.0)
    off = (20.0,) if args.quick else (20.0, 40.0)
    on = (2.0,) if args.quick else (2.0, 4.0)
    runs = [one_run(False, s, rounds, route_s) for s in off]
    runs += [one_run(True, s, 1, route_s) for s in on]
    table = Table(title="bench/loop: the closed loop, 3 drones")
    for col in ("video", "speed-up", "rounds", "flights", "failed", "sim s", "wall s",
                "sim/wall", "flying share"):  # fmt: skip
        table.add_column(col)
    for r in runs:
        table.add_row("on" if r["video"] else "off", f"{r['speedup']:g}", f"{r['rounds']}",
                      f"{r['flights']}", f"{len(r['failed'])}", f"{r['sim_s']:.0f}",
                      f"{r['wall_s']:.0f}", f"{r['sim_per_wall']:.1f}",
                      f"{r['fly_share']:.0%}")  # fmt: skip
    Console().print(table)
    held_off = [r["sim_per_wall"] for r in runs if not r["video"] and r["held"]]
    held_on = [r["sim_per_wall"] for r in runs if r["video"] and r["held"]]
    targets = [
        target("video off: sim s per wall s, held", max(held_off, default=0.0), 20.0, "x", ">="),
        target("video on: sim s per wall s, held", max(held_on, default=0.0), 1.0, "x", ">="),
    ]
    out = write_results("loop", quick=args.quick, targets=targets, runs=runs)
    plot(runs, results_path("loop", ".png"))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
