"""Claim: ``skyquery process`` over a process pool of 2 workers processes flights at least
1.3x as fast as in one process on 2 cores, and Ray and the pool write the very tables the
single process writes.

K simulated flights of one region (world seed 1, 960 x 540 at 5 fps, 30 s each; the
simulation is not timed) go through every stage: ingest, the fast alignment (a chain: each
flight against the map of the ones before it), the change-aware car detector (a small model
trained first, on a separate flight; its accuracy does not matter here, its cost per frame
does) and the parking program's incremental update. The same flights run three times, each
into a fresh store: in process, in a pool of 2 processes, and on a local Ray with 2 CPUs.
Per run: the wall time, and each stage's share (from the progress callbacks: the seconds
from a stage's first to its last unit). The tables of the three runs (frames, global
groups, detections with their ids, the stage marks, every output) are compared.

Targets: pool / in-process speed >= 1.3x; the pool's and Ray's tables equal the single
process's. Ray's speed is reported (its start-up, about 15 s here, is in its wall time).

Usage: ``python bench/process.py [--quick]`` (``--quick``: 3 flights of 10 s). Writes
bench/results/process.json and process.png.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import duckdb
import numpy as np
import pyarrow.parquet as pq
from rich.console import Console
from rich.table import Table

from _common import StageClock, results_path, target, write_results
from skyquery.engine import parse_project
from skyquery.pipeline.executors import make_executor
from skyquery.pipeline.process import STAGES, process_flights
from skyquery.sim import Route, ScenarioParams, World, WorldParams, run_flight
from skyquery.store import Catalog
from skyquery.store.models import register_model

ROOT = Path(__file__).resolve().parents[1]
PROGRAM = ROOT / "examples" / "programs" / "parking.sky"
KINDS = ("inprocess", "processes", "ray")


def make_flights(root: Path, n: int, seconds: float) -> list[Path]:
    """``n`` passes over the same streets, 20 m apart, one every 10 minutes."""
    world = World(WorldParams(seed=1))
    out = []
    for k in range(n):
        d = root / f"f{k}"
        y = -40.0 + 20.0 * (k % 5)
        run_flight(
            world,
            Route(np.array([[-80.0, y], [80.0, y]]), loop=True),
            ScenarioParams(seed=100 + k, minutes=seconds / 60.0, fps=5.0, camera_scale=0.5,
                           flight_id=f"f{k}", start_t=1715695200.0 + 600.0 * k),
            d,
        )  # fmt: skip
        out.append(d)
    return out


def train_model(root: Path, quick: bool) -> Path:
    """A small change-aware car model, trained on its own flight."""
    from skyquery.detect.train import TrainParams, flight_samples, train

    flight = make_flights(root / "train", 1, 10.0)[0]
    params = TrainParams(cls="car", epochs=1 if quick else 3, steps_per_epoch=10, patience=1)
    out = root / "car-model"
    train(flight_samples(flight, params, poses="fast"), params, out)
    return out


def tables(store: Path, out: Path) -> dict[str, Any]:
    """What a run wrote: the store's stage tables and every output."""
    con = duckdb.connect(str(store), read_only=True)
    try:
        got: dict[str, Any] = {
            t: con.sql(q).fetchall()
            for t, q in (
                ("frames", "SELECT * FROM frames ORDER BY ALL"),
                ("groups", "SELECT * FROM global_groups ORDER BY ALL"),
                ("detections", "SELECT * FROM detections ORDER BY id"),
                ("stages", "SELECT flight_id, stage, key FROM process_stages ORDER BY ALL"),
            )
        }
    finally:
        con.close()
    for f in sorted(out.glob("*.parquet")):
        got[f.name] = _nan_equal(pq.read_table(f).to_pylist())
    return got


def _nan_equal(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows with every NaN as the string "nan", so that equal tables compare equal."""
    return [{k: "nan" if isinstance(v, float) and v != v else v for k, v in r.items()}
            for r in rows]  # fmt: skip


def run_once(kind: str, flights: list[Path], model: Path, work: Path) -> dict[str, Any]:
    """One run into a fresh store; its wall time, stage spans and tables."""
    store, out = work / f"{kind}.duckdb", work / f"{kind}-out"
    with Catalog.open(store) as cat:
        register_model(cat, "car_model", model, "car")
    project = parse_project([(PROGRAM.name, PROGRAM.read_text())])
    tick = StageClock()
    t0 = time.perf_counter()
    ex = make_executor(kind, workers=2)
    try:
        rep = process_flights(flights, store, project=project, out=out, executor=ex,
                              progress=tick)  # fmt: skip
    finally:
        ex.close()
    wall = time.perf_counter() - t0
    if rep.failed:
        raise SystemExit(f"{kind}: {rep.failed[0].error}")
    return {
        "kind": kind,
        "wall_s": wall,
        "stage_span_s": {s: tick.span_s(s) for s in STAGES if s in tick.first},
        # When each stage ran, in seconds from the run's start (they overlap).
        "stage_window_s": {
            s: [tick.first[s] - t0, tick.last[s] - t0] for s in STAGES if s in tick.first
        },
        "engine_new": rep.engine_new,
        "tables": tables(store, out),
    }


def plot(runs: list[dict[str, Any]], path: Path) -> None:
    """Wall time per executor, split into the stages' spans."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for i, r in enumerate(runs):
        ax.barh(i, r["wall_s"], color="lightgrey", label="wall" if i == 0 else None)
        for k, s in enumerate(STAGES):
            if s not in r["stage_window_s"]:
                continue
            lo, hi = r["stage_window_s"][s]
            y = i - 0.3 + 0.15 * k  # one lane per stage: they overlap in time
            ax.barh(y, max(hi - lo, 0.05), left=lo, height=0.13, color=f"C{k}",
                    label=s if i == 0 else None)  # fmt: skip
    ax.set_yticks(range(len(runs)), [r["kind"] for r in runs])
    ax.set_xlabel("seconds from the start (grey: wall; colours: when each stage ran)")
    ax.set_title("skyquery process on 2 cores, by executor")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 flights of 10 s")
    ap.add_argument("--flights", type=int, default=6, help="flights of the full run")
    ap.add_argument("--seconds", type=float, default=30.0, help="seconds per flight")
    args = ap.parse_args()
    n, secs = (3, 10.0) if args.quick else (args.flights, args.seconds)
    con = Console()
    with tempfile.TemporaryDirectory(prefix="skyquery-bench-process-") as tmp:
        root = Path(tmp)
        flights = make_flights(root / "flights", n, secs)
        model = train_model(root, args.quick)
        runs = [run_once(k, flights, model, root) for k in KINDS]
    ref = runs[0]["tables"]
    same = {r["kind"]: r["tables"] == ref for r in runs[1:]}
    rows = {k: len(v) for k, v in ref.items()}
    for r in runs:
        del r["tables"]
    t = Table(title=f"skyquery process: {n} flights x {secs:g} s, 960x540 at 5 fps")
    for col in ("executor", "wall s", *STAGES, "tables = in-process"):
        t.add_column(col)
    for r in runs:
        t.add_row(
            r["kind"],
            f"{r['wall_s']:.1f}",
            *(f"{r['stage_span_s'].get(s, 0.0):.1f}" for s in STAGES),
            "-" if r["kind"] == "inprocess" else str(same[r["kind"]]),
        )
    con.print(t)
    wall = {r["kind"]: r["wall_s"] for r in runs}
    targets = [
        target(
            "process pool (2) / in-process speed",
            wall["inprocess"] / wall["processes"],
            1.3,
            "x",
            ">=",
        ),
        target(
            "pool's tables equal the single process's", float(same["processes"]), 1.0, "bool", ">="
        ),
        target("Ray's tables equal the single process's", float(same["ray"]), 1.0, "bool", ">="),
    ]
    out = write_results(
        "process",
        quick=args.quick,
        targets=targets,
        flights=n,
        seconds_per_flight=secs,
        frames_per_flight=int(secs * 5),
        rows=rows,
        runs=runs,
        ray_over_inprocess_speed=wall["inprocess"] / wall["ray"],
    )
    plot(runs, results_path("process", ".png"))
    for g in targets:
        con.print(f"target {g['name']}: {g['value']:.3g} {g['compare']} {g['goal']:g} "
                  f"-> {'met' if g['met'] else 'NOT met'}")  # fmt: skip
    con.print(f"wrote {out}")


if __name__ == "__main__":
    main()
