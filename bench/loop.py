"""Claim: the closed loop (priorities → routes → 3 drones over MAVLink → process) runs
unattended at >= 20x real time with video off, and reports how fast it runs with video on.

Each run is ``skyquery loop`` in process (:func:`skyquery.pipeline.loop.run_loop`): 3
simulated drones over the simulated city (world seed 0) running ``parking.sky``, a fresh
store and folder. With video off, detections are the simulator's true objects with noise
(every flight still flown over MAVLink); with video on, each flight's 960 x 540 video is
rendered on landing (at 5 fps unless a run says otherwise) and goes through ingest, the fast
alignment and the registered car detector: the trained change-aware model of ``make models``
(:func:`skyquery.detect.demo.demo_models`, cached under ``models/``), and in one run the
classical background-subtraction baseline for the cost per frame of a detector without the
network. Each run also reports the parking program's spots F1 against the simulator's truth.

The vehicles' clock runs at the speed-up whatever the loop does, so simulated seconds per
wall second equal the speed-up as long as the loop keeps up; what the speed-up costs is
failed missions (a controller that cannot answer its vehicle in time) and drones idle on
their pads while the flights are processed. So each run reports: simulated seconds per
wall second, missions flown and failed, and the share of wall time spent flying (the rest
is processing, with the drones charging on their pads). A run "holds" a speed-up when no
mission failed.

Targets: video off, the highest speed-up held >= 20x; video on (trained detector, 5 fps),
the highest held >= 1x (the issue's 1x on 2 cores; reported with the speed-ups tried). The
frame-rate sweep runs at 4x: a frame rate held at 4x is held at 1x, which has four times the
wall time per simulated second, so the highest one held is a lower bound on the issue's
"highest frame rate at 1x" (measured at 4x so that the sweep fits in half an hour).

Usage: ``python bench/loop.py [--quick]`` (``--quick``: 2 rounds of 60 s routes with video
off at 20x, one round with video on at 2x; the full run: 3 rounds of 180 s routes at 20x and
40x with video off; one round each with video on: the trained model at 5 fps and 2x, 4x,
and at 10 and 20 fps and 4x, the background baseline at 5 fps and 4x). Writes
bench/results/loop.json and loop.png.

**The scheduling comparison** (``python bench/loop.py --schedule [--quick] [--days D]``):
the paper's scheduling result through the real loop instead of the scheduling simulation.
Two loops, each in its own process and folder, over the same city and agents, 3 drones,
video off (noisy true objects; every flight flown over MAVLink), for ``--days`` simulated
days: one runs ``parking.sky`` as it is (``ForecastRates(raw, SimpleGaussian)``, routing by
the forecast's variance), the other the same program with the rates line replaced by
``TTLRates(raw, ttl)`` with the scheduling experiment's ``ttl``
(:class:`skyquery.experiments.scheduling.ScheduleParams`). After each round the loop scores
the program's count matrices against the true parked cars per cell
(:mod:`skyquery.pipeline.loop_score`); as in the scheduling experiment, ForecastRates is
scored on its forecast (``counts``) and TTLRates on the program's latest counts (``raw``).
The target: ForecastRates' mean error over the days (after the first, its warm-up) below
TTLRates'. **Checkpoints**: the loops live in ``--work`` (default ``out/loop-schedule``);
a run stopped at any point (Ctrl-C, a kill) and started again with the same command
resumes both loops where they stood, and a larger ``--days`` carries them on.
``--quick``: 1 simulated day (72 min of wall time at the default 20x; 3 days take 3.6 h).
Writes bench/results/loop_schedule.json and .png.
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

from _common import ROOT, results_path, target, write_results
from skyquery.pipeline.loop import DEFAULT_PROGRAM, LoopParams, run_loop

#: The two priority policies compared, and the matrix each is scored on (the scheduling
#: experiment's pairing: ForecastRates' forecast, TTLRates' latest observations).
POLICIES: dict[str, str] = {"ForecastRates": "counts", "TTLRates": "raw"}
#: The line of parking.sky that the TTLRates program replaces.
FORECAST_LINE = "rates, counts = ForecastRates(raw, SimpleGaussian)"
DAY_S = 86400.0


#: The car detectors a video-on run can register as ``car_model``.
DETECTORS = ("trained", "background")


def car_model_dir(detector: str, root: Path) -> Path:
    """The model directory of ``detector``: the demo's trained car model (trained once and
    cached under ``models/``), or the background-subtraction baseline written into ``root``."""
    if detector == "trained":
        from skyquery.detect.demo import demo_models

        return demo_models(ROOT / "models")["car"]
    if detector == "background":
        from skyquery.detect.baselines import background_model

        return background_model(root / "bg-car", "car", (4.5, 1.9), 0.3)
    raise SystemExit(f"expected a detector in {DETECTORS}, got {detector!r}")


def register_car_model(store: Path, model: Path) -> None:
    """Register ``model`` as ``car_model`` in ``store``."""
    from skyquery.store import Catalog
    from skyquery.store.models import register_model

    with Catalog.open(store) as cat:
        register_model(cat, "car_model", model, "car")


def one_run(video: bool, speedup: float, rounds: int, route_s: float, fps: float = 5.0,
            detector: str = "trained") -> dict[str, Any]:  # fmt: skip
    """One loop, in a fresh folder; its figures."""
    with tempfile.TemporaryDirectory(prefix="bench-loop-") as tmp:
        root = Path(tmp)
        store = root / "s.duckdb"
        models = {"car_model": "groundtruth"}
        if video:
            register_car_model(store, car_model_dir(detector, root))
            models = {"car_model": "car_model"}
        p = LoopParams(drones=3, rounds=rounds, speedup=speedup, video=video, models=models,
                       max_route_s=route_s, fps=fps, video_scale=0.5)  # fmt: skip
        t0 = time.monotonic()
        s = run_loop(store, root / "loop", p)
        wall = time.monotonic() - t0
        st = json.loads((root / "loop" / "loop.json").read_text())
    fly = sum(r.get("fly_wall_s", 0.0) for r in st["rounds"])
    return {
        "video": video,
        "detector": detector if video else "groundtruth",
        "fps": fps if video else None,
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
        "spots_f1": s.spots_f1,
    }


def run_label(r: dict[str, Any]) -> str:
    """``video off, 20x`` or ``trained, 5 fps, 4x``."""
    if not r["video"]:
        return f"video off, {r['speedup']:g}x"
    return f"{r['detector']}, {r['fps']:g} fps, {r['speedup']:g}x"


def plot(runs: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.2))
    labels = [run_label(r).replace(", ", "\n") for r in runs]
    colours = ["tab:green" if r["held"] else "tab:red" for r in runs]
    ax.bar(range(len(runs)), [r["sim_per_wall"] for r in runs], color=colours)
    ax.axhline(20.0, color="k", ls="--", lw=1, label="target, video off (20x)")
    ax.axhline(1.0, color="grey", ls=":", lw=1, label="real time")
    ax.set_xticks(range(len(runs)), labels, fontsize=7)
    ax.set_ylabel("simulated s per wall s")
    ax.set_title("Closed loop, 3 drones (green: no mission failed)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------- the scheduling comparison


def policy_program(policy: str, folder: Path) -> Path:
    """The program of ``policy``: parking.sky itself, or with its rates from TTLRates."""
    if policy == "ForecastRates":
        return DEFAULT_PROGRAM
    from skyquery.experiments.scheduling import ScheduleParams

    text = DEFAULT_PROGRAM.read_text(encoding="utf-8")
    if FORECAST_LINE not in text:
        raise SystemExit(f"expected the line {FORECAST_LINE!r} in {DEFAULT_PROGRAM}, got none")
    path = folder / "parking_ttl.sky"
    ttl = ScheduleParams().ttl
    path.write_text(text.replace(FORECAST_LINE, f"rates = TTLRates(raw, {ttl})"), encoding="utf-8")
    return path


#: The comparison's survey height. The program's cells are 64 m; at 40 m the 63-degree
#: camera sees 49 x 28 m, a third of a cell, and a visit counted 37 to 39 % of the cell's
#: parked cars (two rounds, 31 cell visits). At 95 m it sees 117 x 66 m and a visit counted
#: 89 to 103 % (40 visits): the counts are then measurements of the cell, as the
#: scheduling experiment's observations are. (EU and US open-category ceiling: 120 m.)
SCHEDULE_ALT_M = 95.0


def schedule_params(days: float, speedup: float) -> LoopParams:
    """The comparison's loop: 3 drones at ``SCHEDULE_ALT_M``, 15-minute routes hovering
    150 s per cell (video off, a car counts as parked after 120 s watched), position
    telemetry at 2 Hz."""
    return LoopParams(drones=3, sim_hours=days * 24.0, speedup=speedup, max_route_s=900.0,
                      dwell_s=150.0, telemetry_hz=2.0, alt_m=SCHEDULE_ALT_M)  # fmt: skip


def schedule_run(policy: str, work: Path, days: float, speedup: float) -> str:
    """One policy's loop in ``work/<policy>`` (resumed when it exists); its folder."""
    folder = work / policy
    folder.mkdir(parents=True, exist_ok=True)
    program = policy_program(policy, folder)
    run_loop(folder / "store.duckdb", folder / "loop", schedule_params(days, speedup),
             program=program)  # fmt: skip
    return str(folder)


def loop_state(folder: Path) -> dict[str, Any] | None:
    """A loop folder's ``loop.json`` (None before its first round)."""
    path = folder / "loop" / "loop.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))  # type: ignore[no-any-return]
    except (OSError, ValueError):
        return None


def run_schedule(work: Path, days: float, speedup: float) -> None:
    """Both policies' loops at once, each in its own process, with a progress bar each."""
    import concurrent.futures as cf
    import multiprocessing as mp

    from rich.progress import Progress

    start_s = schedule_params(days, speedup).start_s
    with cf.ProcessPoolExecutor(len(POLICIES), mp_context=mp.get_context("spawn")) as pool, \
            Progress() as bar:  # fmt: skip
        futs = {pol: pool.submit(schedule_run, pol, work, days, speedup) for pol in POLICIES}
        tasks = {pol: bar.add_task(f"{pol} (simulated days)", total=days) for pol in POLICIES}
        while not all(f.done() for f in futs.values()):
            for pol in POLICIES:
                st = loop_state(work / pol)
                if st is not None:
                    bar.update(tasks[pol], completed=(st["sim_t_s"] - start_s) / DAY_S)
            time.sleep(2.0)
        for f in futs.values():
            f.result()


#: The parking program's cell (``ToMatrix(parked, Count, 64)`` in parking.sky).
PARKING_CELL_M = 64.0


def visit_coverage(folder: Path, st: dict[str, Any]) -> dict[str, float]:
    """How much of a visited cell's parked cars the program counted, over the rounds.

    For each round, the parking cells with a ``raw`` row in the round's time span: their
    largest count in the round, summed, against the cars truly parked there at the round's
    end, summed. A ratio near 1 means that a visit measures the whole cell.
    """
    import numpy as np

    from skyquery.geo.grid import Grid
    from skyquery.pipeline.loop_score import parking_cells, read_matrix, true_counts
    from skyquery.pipeline.loop_truth import CityTruth
    from skyquery.sim.world import World, WorldParams

    m = read_matrix(folder / "loop" / "outputs", "raw")
    world = World(WorldParams(seed=0))
    city = CityTruth(world, 0)
    grid = Grid.covering(world.bounds_m, PARKING_CELL_M)
    parking = set(parking_cells(city, grid).tolist())
    visits, counted, truth = 0, 0.0, 0.0
    for r in st["rounds"]:
        if m is None or r.get("t0_s") is None:
            continue  # a resumed round has no start time
        sel = (m.t >= r["t0_s"]) & (m.t <= r["t1_s"])
        true_now = true_counts(city, grid, r["t1_s"])
        for c in np.unique(m.cell_id[sel]).tolist():
            if c in parking:
                visits += 1
                counted += float(np.nanmax(m.value[sel & (m.cell_id == c)]))
                truth += float(true_now[c])
    return {"cell_visits": visits, "counted": counted, "truth": truth,
            "ratio": counted / truth if truth > 0 else float("nan")}  # fmt: skip


def policy_series(st: dict[str, Any], start_s: float) -> dict[str, Any]:
    """A loop's error series (per round: day, each scored matrix's error) and its counts."""
    rounds = [r for r in st["rounds"] if r.get("error")]
    t_day = [(r["t1_s"] - start_s) / DAY_S for r in rounds]
    names = sorted({k for r in rounds for k in r["error"]})
    errors = {n: [r["error"].get(n, float("nan")) for r in rounds] for n in names}
    failed = sum(len(r["failed"]) for r in st["rounds"])
    wall = sum(r.get("wall_s", 0.0) for r in st["rounds"])
    return {"t_day": t_day, "error": errors, "rounds": st["rounds_done"],
            "flights": len(st["processed"]), "failed": failed, "wall_s": wall,
            "sim_days": (st["sim_t_s"] - start_s) / DAY_S}  # fmt: skip


def mean_after(t_day: list[float], err: list[float], warmup_day: float) -> float:
    """The mean of ``err`` over the rounds that ended after ``warmup_day``."""
    import numpy as np

    t, e = np.asarray(t_day), np.asarray(err, dtype=float)
    if len(t) != len(e):  # the matrix was never written
        return float("nan")
    keep = (t >= warmup_day) & np.isfinite(e)
    return float(e[keep].mean()) if keep.any() else float("nan")


def plot_schedule(series: dict[str, dict[str, Any]], warmup_day: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    colours = {"ForecastRates": "tab:blue", "TTLRates": "tab:orange"}
    for pol, name in POLICIES.items():
        s = series[pol]
        err = s["error"].get(name, [float("nan")] * len(s["t_day"]))
        ax.plot(s["t_day"], err, color=colours[pol], lw=1.2,
                label=f"{pol} ({name})")  # fmt: skip
    fr = series["ForecastRates"]
    if "raw" in fr["error"]:
        ax.plot(fr["t_day"], fr["error"]["raw"], color=colours["ForecastRates"], lw=0.8,
                ls=":", label="ForecastRates (raw, its latest counts)")  # fmt: skip
    if "truth" in fr["error"]:
        ax.plot(fr["t_day"], fr["error"]["truth"], color="grey", lw=0.8, ls="--",
                label="mean true count (error of 0 everywhere)")  # fmt: skip
    ax.axvline(warmup_day, color="k", lw=0.8, ls="-.", label="end of warm-up")
    ax.set_xlabel("simulated day")
    ax.set_ylabel("counts error (cars per parking cell)")
    ax.set_title("Closed loop, 3 drones, parking.sky: counts error against the truth")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def schedule_main(args: argparse.Namespace) -> None:
    days = args.days if args.days is not None else (1.0 if args.quick else 3.0)
    speedup = args.speedup
    work = args.work
    if not args.report_only:
        run_schedule(work, days, speedup)
    start_s = schedule_params(days, speedup).start_s
    series = {}
    for pol in POLICIES:
        st = loop_state(work / pol)
        if st is None:
            raise SystemExit(f"expected the loop state of {pol} in {work / pol}, got none")
        series[pol] = policy_series(st, start_s)
        series[pol]["visit_coverage"] = visit_coverage(work / pol, st)
    warmup_day = 1.0 if days >= 2.0 else days / 4.0
    table = Table(title=f"bench/loop --schedule: {days:g} simulated days, 3 drones")
    for col in ("policy", "scored", "mean error", "rounds", "flights", "failed missions",
                "sim days", "wall s", "visit counts / truth"):  # fmt: skip
        table.add_column(col)
    means = {}
    for pol, name in POLICIES.items():
        s = series[pol]
        means[pol] = mean_after(s["t_day"], s["error"].get(name, []), warmup_day)
        table.add_row(pol, name, f"{means[pol]:.3f}", f"{s['rounds']}", f"{s['flights']}",
                      f"{s['failed']}", f"{s['sim_days']:.2f}", f"{s['wall_s']:.0f}",
                      f"{s['visit_coverage']['ratio']:.2f}")  # fmt: skip
    Console().print(table)
    ratio = means["ForecastRates"] / means["TTLRates"]
    min_days = min(s["sim_days"] for s in series.values())
    targets = [
        target("counts error, ForecastRates / TTLRates (after warm-up)", ratio, 1.0, "x", "<="),
        target("simulated days, both policies", min_days, 3.0, "days", ">="),
    ]
    fr = series["ForecastRates"]
    out = write_results("loop_schedule", quick=args.quick, targets=targets, days=days,
                        speedup=speedup, warmup_day=warmup_day, mean_error=means,
                        forecast_latest_error=mean_after(fr["t_day"], fr["error"].get("raw", []),
                                                         warmup_day),
                        split="none (one city, world seed 0, agents seed 0; nothing tuned)",
                        work=str(work), series=series)  # fmt: skip
    plot_schedule(series, warmup_day, results_path("loop_schedule", ".png"))
    print(f"wrote {out}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 short rounds per speed-up")
    ap.add_argument(
        "--schedule",
        action="store_true",
        help="the ForecastRates / TTLRates comparison over simulated days",
    )
    ap.add_argument(
        "--days", type=float, default=None, help="simulated days of the comparison (3; --quick: 1)"
    )
    ap.add_argument(
        "--speedup",
        type=float,
        default=20.0,
        help="the comparison's simulated seconds per wall second",
    )
    ap.add_argument(
        "--report-only",
        action="store_true",
        help="fly nothing: write the comparison's results from --work as it is",
    )
    ap.add_argument("--work", type=Path, default=ROOT / "out" / "loop-schedule",
                    help="the comparison's loops (resumed when present)")  # fmt: skip
    args = ap.parse_args()
    if args.schedule:
        schedule_main(args)
        return
    rounds, route_s = (2, 60.0) if args.quick else (3, 180.0)
    off = (20.0,) if args.quick else (20.0, 40.0)
    # Video on: (detector, fps, speed-up), one round each.
    on = [("trained", 5.0, 2.0)] if args.quick else [
        ("trained", 5.0, 2.0), ("trained", 5.0, 4.0), ("trained", 10.0, 4.0),
        ("trained", 20.0, 4.0), ("background", 5.0, 4.0)]  # fmt: skip
    runs = [one_run(False, s, rounds, route_s) for s in off]
    runs += [one_run(True, s, 1, route_s, fps=f, detector=d) for d, f, s in on]
    table = Table(title="bench/loop: the closed loop, 3 drones")
    for col in ("run", "rounds", "flights", "failed", "sim s", "wall s", "sim/wall",
                "flying share", "spots F1"):  # fmt: skip
        table.add_column(col)
    for r in runs:
        f1 = "-" if r["spots_f1"] is None else f"{r['spots_f1']:.3f}"
        table.add_row(run_label(r), f"{r['rounds']}", f"{r['flights']}", f"{len(r['failed'])}",
                      f"{r['sim_s']:.0f}", f"{r['wall_s']:.0f}", f"{r['sim_per_wall']:.1f}",
                      f"{r['fly_share']:.0%}", f1)  # fmt: skip
    Console().print(table)
    held_off = [r["sim_per_wall"] for r in runs if not r["video"] and r["held"]]
    trained5 = [r for r in runs if r["video"] and r["detector"] == "trained" and r["fps"] == 5.0]
    held_on = [r["sim_per_wall"] for r in trained5 if r["held"]]
    fps_held = [r["fps"] for r in runs if r["video"] and r["detector"] == "trained"
                and r["speedup"] >= 4.0 and r["held"]]  # fmt: skip
    targets = [
        target("video off: sim s per wall s, held", max(held_off, default=0.0), 20.0, "x", ">="),
        target(
            "video on, trained car model at 5 fps: sim s per wall s, held",
            max(held_on, default=0.0),
            1.0,
            "x",
            ">=",
        ),
    ]
    extra = {"highest_fps_held_at_4x": max(fps_held, default=None),
             "fps_note": "the trained model's highest frame rate held at 4x, a lower bound on "
                         "the highest held at 1x"}  # fmt: skip
    out = write_results("loop", quick=args.quick, targets=targets, runs=runs, **extra)
    plot(runs, results_path("loop", ".png"))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
