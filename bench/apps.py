"""Claim: the paper's three applications find what the simulated world holds, end to end.

End to end is the whole chain (rendered video → alignment → trained detectors → engine),
and the fast alignment reaches its best F1 at least 10x faster than OrthoimageSIFT
reaches the same F1.

The parking, pedestrian and hazard programs (``examples/programs/*.sky``, run as one
project, unchanged but for the parking grid) run over a simulated city (the default
600 m world of a seed) in two ways, scored by the same rules against the simulator's truth:

* **the whole chain** (:mod:`_apps_chain`): one drone flies round the block that holds
  the landing pad (its four streets), sortie after sortie, with video on (960 x 540 at
  5 fps); each flight goes through ``skyquery process`` (ingest, an aligner, the demo's
  trained change-aware car and pedestrian detectors, ``detect.demo.demo_models``, and the
  programs' incremental update). The grid: every aligner (fast, fast without optical flow,
  OrthoimageSIFT against the world's orthoimage, DirectGeoRef) at several processing
  scales over the first sortie(s); the fast method at its default scale over every sortie.
* **the ground-truth source** (the engine alone): the simulator's true objects with noise
  (position jitter, misses, false positives) in place of video, alignment and detection,
  on the very same rendered flights (so the cost of real detection and alignment shows),
  and over a long fleet in fast mode (no video: drones survey the whole city lawn-mower
  style for hours).

Processing time per frame is the alignment's (what the paper's alignment figure plots;
for OrthoimageSIFT the orthoimage's keypoints, computed once, are left out as in the
paper) and, beside it, the whole chain's (alignment, both detectors, the engine).

Seeds: the detectors' operating points (the lowest score kept, per model:
``MIN_SCORES``) were chosen by ``--tune`` on world seed 0 (bench/results/apps_tune.json:
the fast chain there at every candidate); the targets are read on world seed 1
(``--report-seed``), which the tuning never saw. The full run also runs the long
ground-truth run on seed 0. The scoring rules, the ground-truth noise and the grids'
cells come from earlier work on another world (seed 7, the detectors' training city).

Scores (the matching rules; all one-to-one, maximum matchings; :mod:`_apps_score`):

* **spots** (the thinned cells of ``spots``, value 1) against the simulated parking spots
  that could have been seen as parked: a spot counts when a car parked in it was in view, in
  one stay, over at least 120 s (the program's ``duration > 120``) from first to last
  sighting. A thinned cell and a spot may match when the spot's polygon comes within one
  cell side of the cell's square. F1 from the maximum one-to-one matching.
* **ped_road** and **hazards** are scored per *sighting*, because the programs, as written,
  report per sighting: ``ObjectTracking`` links detections within one flight's consecutive
  frames and neither program has a ``Merge``, so an event that a drone sees on two passes
  is two rows. A *sighting* is a maximal run of one flight's frames in which the event's
  object is in view (in ``objects.csv``) during the event, gaps of at most 1 s bridged
  (what a person labelling the video would mark as one instance, as the paper's
  hand-labelled ground truth does). A sequence and a sighting may match when the sequence
  comes from that flight, overlaps the run in time, and its detections come from the
  event's object (majority object id; the ground-truth source only) or pass within 3 m of
  the event during the run. The per-event score (one truth row per event with a counted
  sighting; any sequence may match its event) is reported beside it; for hazards it is
  also a target, with the same goal, named "reported": the bench's pass/fail stays on the
  per-sighting score, the paper's unit.
* **ped_road** sightings count when the walker was in view on the carriageway (kerb to
  kerb, not the 0.5 m stepped beyond each kerb) in at least 4 frames, the program's
  ``length > 3``.
* **hazards** sightings count when they last more than 5 s (the program's
  ``duration > 5``).
* **counts MAE**: for each row of ``counts`` (cell, observation time), the true number of
  cars parked (by ``parked_intervals.csv``) with their spot's centre in the cell at that
  time; mean absolute error over rows.

Targets (report seed, the whole chain with the fast method over every sortie): spots F1
>= 0.9, ped_road F1 >= 0.8, hazards F1 >= 0.9 (per sighting; per event reported); and the
speed ratio: OrthoimageSIFT's alignment time per frame at the cheapest scale whose mean F1
over the three applications comes within 0.02 of the fast method's best, over the fast
method's time at its best, >= 10x. Where OrthoimageSIFT never comes within 0.02, the ratio
is taken against its most accurate scale and the JSON says so (``speed_ratio.reached``).

Usage: ``python bench/apps.py [--quick]``. ``--quick``: seed 1 only, two 1-minute
sorties, the grid at two scales on the first, the long ground-truth run 0.25 drone-hours.
The full run's sizes are its options' defaults (``--help``); every size that ran is in
the JSON's ``setup``. Writes bench/results/apps.json, apps.png (the chain's spots map)
and apps_chain.png (F1 against processing time per frame, per application).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Collection, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from PIL import Image
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _apps_chain import (
    ChainConfig,
    VideoSetup,
    keep_scores_above,
    register_demo_models,
    render_flights,
    run_chain,
)
from _apps_score import APPS, AppScores, prf, score_apps, speed_ratio
from _common import results_path, target, write_results
from skyquery.detect.demo import demo_models
from skyquery.engine import parse_project
from skyquery.engine.context import DetectionSource, MemoryContext
from skyquery.engine.dataframes import Detections, Frame
from skyquery.engine.execute import Executor
from skyquery.engine.ops.detection import GroundTruthParams, GroundTruthSource
from skyquery.engine.plan import PlanParams, plan_project
from skyquery.engine.project import Project
from skyquery.engine.runner import RunParams
from skyquery.flight.groundtruth import WORLD_DIR, read_world_truth
from skyquery.geo.grid import Grid
from skyquery.geo.raster import rasterize_mask
from skyquery.sim.agents import AgentsParams
from skyquery.sim.drone import DroneParams, Route
from skyquery.sim.fleet import FleetParams, run_fleet
from skyquery.sim.world import World, WorldParams

ROOT = Path(__file__).resolve().parents[1]
PROGRAMS = ("parking.sky", "pedestrians.sky", "hazards.sky")
MODELS = {"car_model": "car", "ped_model": "pedestrian"}
#: The fast method at the default processing scale of ``skyquery process``.
FAST = ChainConfig("fast", 0.25)
#: The detectors' operating points (lowest score kept, by model name), chosen by
#: ``--tune`` on world seed 0 (bench/results/apps_tune.json) and used on every seed.
MIN_SCORES = {"car_model": 0.1, "ped_model": 0.2}
#: The operating points ``--tune`` tries.
TUNE_CAR = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5)
TUNE_PED = (0.2, 0.3, 0.4)
#: The tuning's first pass: detection only (the programs' models, nothing after them).
DETECT_ONLY = (
    "cars = ObjectDetection(Video, 'car_model')\nped = ObjectDetection(Video, 'ped_model')\n"
)


@dataclass
class ClassModels:
    """Serves each named model as the ground-truth source's detections of one class."""

    source: GroundTruthSource
    classes: dict[str, str]

    def models(self) -> Collection[str]:
        return list(self.classes)

    def detections(self, model: str, flight_ids: Sequence[str]) -> Detections:
        d = self.source.detections("groundtruth", flight_ids)
        return d[d.cls == self.classes[model]]


def write_layer(polys: list[shapely.Polygon], grid: Grid, path: Path) -> None:
    """A white-on-black PNG of ``polys`` on ``grid`` with a ``.pgw`` world file."""
    mask = rasterize_mask(polys, grid)
    img = (mask[::-1] * 255).astype(np.uint8)  # grid rows run south to north
    Image.fromarray(img, mode="L").save(path)
    x0, _, _, y1 = grid.bounds_m
    c = grid.cell_m
    path.with_suffix(".pgw").write_text(f"{c}\n0\n0\n{-c}\n{x0 + c / 2}\n{y1 - c / 2}\n")


# ------------------------------------------------------------------ set-up


@dataclass(frozen=True)
class Setup:
    """One bench configuration (the long ground-truth run's fleet, the noise, the grids)."""

    hours: float = 3.0
    n_drones: int = 2
    fps: float = 5.0
    spacing_m: float = 40.0
    speed_mps: float = 6.0
    crossings_per_h: float = 1200.0
    cycle_stops_per_h: float = 60.0
    jitter_m: float = 0.05
    miss_rate: float = 0.05
    false_positives_per_frame: float = 0.05
    parking_cell_m: float = 2.5
    cell_m: float = 1.5
    noise_seed: int = 0
    fleet_seed: int = 1

    @property
    def noise(self) -> GroundTruthParams:
        """The ground-truth source's noise."""
        return GroundTruthParams(jitter_m=self.jitter_m, miss_rate=self.miss_rate,
                                 false_positives_per_frame=self.false_positives_per_frame,
                                 seed=self.noise_seed)  # fmt: skip


def simulate_long(world: World, s: Setup, work: Path) -> list[Path]:
    """Fly the long fleet in fast mode (no video); the flight directories."""
    x0, y0, x1, y1 = world.bounds_m
    m = 10.0
    route = Route.lawnmower((x0 + m, y0 + m, x1 - m, y1 - m), s.spacing_m)
    fp = FleetParams(
        seed=s.fleet_seed, n_drones=s.n_drones, hours=s.hours, fps=s.fps, stagger_minutes=17.0,
        drone=DroneParams(speed_mps=s.speed_mps),
        agents=AgentsParams(
            seed=s.fleet_seed, crossings_per_h=s.crossings_per_h,
            cycle_stops_per_h=s.cycle_stops_per_h,
        ),
    )  # fmt: skip
    # A reused --work holds the previous run's fleet, which this run replaces.
    res = run_fleet(world, [route], fp, work / "fleet", overwrite=True)
    return [f.out_dir for f in res.flights]


def write_programs(world: World, s: Setup, work: Path) -> Project:
    """The project and its Import layers in ``work``; the parking grid at ``parking_cell_m``."""
    x0, y0, x1, y1 = world.bounds_m
    g = Grid((x0, y0), 0.25, (round((y1 - y0) / 0.25), round((x1 - x0) / 0.25)))
    write_layer(list(world.plan.crosswalks), g, work / "crosswalks.png")
    write_layer(list(world.plan.cycle_lanes), g, work / "cycling-lanes.png")
    out = []
    for name in PROGRAMS:
        text = (ROOT / "examples" / "programs" / name).read_text(encoding="utf-8")
        if name == "parking.sky":
            text = text.replace("Count, 64)", f"Count, {s.parking_cell_m:g})")
        (work / name).write_text(text, encoding="utf-8")
        out.append((str(work / name), text))
    return parse_project(out)


def run_groundtruth(
    s: Setup, world: World, project: Project, dirs: list[Path]
) -> tuple[dict[str, Frame], GroundTruthSource, float]:
    """The engine on the ground-truth source, flight by flight; frames, source, seconds."""
    plan = plan_project(project, PlanParams(default_cell_m=s.cell_m), check_files=True)
    gts = GroundTruthSource.from_flight_dirs(dirs, s.noise)
    src: DetectionSource = ClassModels(gts, MODELS)
    ctx = MemoryContext.from_tables(src, gts.footprints, bounds_m=world.bounds_m,
                                    region=world.region)  # fmt: skip
    ex = Executor(plan, ctx, persist=False)
    order = np.argsort(gts.footprints.t, kind="stable")
    flights = list(dict.fromkeys(gts.footprints.flight_id[order].tolist()))
    t0 = time.perf_counter()
    for f in flights:
        ex.run_batch([f])
    run_s = time.perf_counter() - t0
    return {name: ex.frame(name) for name in plan.names}, gts, run_s


def truth_of(dirs: list[Path]) -> tuple[Detections, float, int]:
    """The true objects in view in ``dirs``, the last frame's time and the frame count."""
    gts = GroundTruthSource.from_flight_dirs(dirs)
    return gts.truth, float(np.nanmax(gts.footprints.t)), len(gts.footprints)


def row(sc: AppScores) -> dict[str, float]:
    """The F1s of one run (per sighting for ped_road and hazards; hazards per event too)."""
    return {
        "spots": sc.spots["f1"],
        "ped_road": sc.ped_road["f1"],
        "hazards": sc.hazards["f1"],
        "hazards_per_event": sc.hazards_per_event["f1"],
    }


# ------------------------------------------------------------------ one seed


def run_seed(
    seed: int,
    grid: list[ChainConfig] | None,
    s: Setup,
    v: VideoSetup,
    grid_flights: int,
    models: dict[str, Path],
    work: Path,
    con: Console,
    deadline: float,
) -> dict[str, Any]:
    """Everything one world seed runs: with a ``grid``, the rendered flights, the
    ground-truth source and the chain on them (the fast method at its default scale over
    every sortie, the grid over the first ``grid_flights``); then the long ground-truth
    run.

    A grid configuration whose expected cost (the mean of those run before it) would end
    after ``deadline`` (``time.perf_counter()`` seconds) is skipped and listed under
    ``"skipped"``. JSON-ready, plus the fast chain's scores under ``"_fast_scores"``.
    """
    work.mkdir(parents=True, exist_ok=True)
    world = World(WorldParams(seed=seed))
    project = write_programs(world, s, work)
    out: dict[str, Any] = {"world_seed": seed}

    if grid is None:
        return out | groundtruth_long(world, s, project, work, con)

    t0 = time.perf_counter()
    vdirs = render_flights(world, v, work / "video")
    render_s = time.perf_counter() - t0
    vtruth = read_world_truth(work / "video" / WORLD_DIR)
    parts = {"first": vdirs[:grid_flights], "all": vdirs}
    truths = {k: truth_of(d) for k, d in parts.items()}
    out["video"] = {"flights": len(vdirs), "grid_flights": grid_flights,
                    "frames": {k: t[2] for k, t in truths.items()}, "render_s": render_s,
                    "render_s_per_frame": render_s / max(truths["all"][2], 1)}  # fmt: skip
    gt_rows: dict[str, Any] = {}
    for k, d in parts.items():
        fr, _, e = run_groundtruth(s, world, project, d)
        sc = score_apps(fr, world, vtruth, truths[k][0], truths[k][1])
        gt_rows[k] = {"f1": row(sc), "engine_s": e, **sc.summary()}
    out["groundtruth_video"] = gt_rows
    con.print(f"seed {seed}: ground truth on the video's flights: {_f1s(gt_rows['all']['f1'])}")

    configs = list(dict.fromkeys([FAST, *grid]))
    chain: dict[str, Any] = {}
    skipped: list[str] = []
    costs: list[float] = []
    rp = RunParams(cell_m=s.cell_m, bounds_m=world.bounds_m)
    with Progress(console=con, transient=True) as bar:
        task = bar.add_task(f"seed {seed}: the chain", total=len(configs))
        for cfg in configs:
            bar.advance(task)
            if costs and time.perf_counter() + float(np.mean(costs)) > deadline:
                skipped.append(cfg.label)
                con.print(f"seed {seed}: {cfg.label} skipped (the time budget)")
                continue
            store, dest = work / f"{cfg.label}.duckdb", work / f"{cfg.label}-out"
            store.unlink(missing_ok=True)
            register_demo_models(store, models)
            first = run_chain(parts["first"], cfg, store, dest / "first", project, rp,
                              truths["first"][2], MIN_SCORES)  # fmt: skip
            costs.append(first.wall_s)
            sc = score_apps(first.frames, world, vtruth, truths["first"][0], truths["first"][1])
            entry: dict[str, Any] = {
                "method": cfg.method, "scale": cfg.scale,
                "first": {"f1": row(sc), **first.per_frame(), "wall_s": first.wall_s,
                          **sc.summary()},
            }  # fmt: skip
            ms = 1e3 * first.align_s / max(first.n_frames, 1)
            con.print(f"seed {seed}: {cfg.label} over the first: {_f1s(row(sc))}, "
                      f"align {ms:.1f} ms/frame")  # fmt: skip
            if cfg == FAST:
                n_rest = truths["all"][2] - truths["first"][2]
                rest = run_chain(vdirs, cfg, store, dest / "all", project, rp, n_rest,
                                 MIN_SCORES)  # fmt: skip
                sc = score_apps(rest.frames, world, vtruth, truths["all"][0], truths["all"][1])
                entry["all"] = {"f1": row(sc), **rest.per_frame(), "wall_s": rest.wall_s,
                                **sc.summary()}  # fmt: skip
                out["_fast_scores"] = sc
                con.print(f"seed {seed}: {cfg.label} over every sortie: {_f1s(row(sc))}")
            chain[cfg.label] = entry
    out["chain"] = chain
    out["skipped"] = skipped
    # After the chain, so that the time budget goes to the grid first.
    return out | groundtruth_long(world, s, project, work, con)


def groundtruth_long(
    world: World, s: Setup, project: Project, work: Path, con: Console
) -> dict[str, Any]:
    """The long ground-truth run: the fleet in fast mode, the engine, the scores."""
    seed = world.params.seed
    out: dict[str, Any] = {}
    t0 = time.perf_counter()
    long_dirs = simulate_long(world, s, work)
    sim_s = time.perf_counter() - t0
    frames, gts, eng_s = run_groundtruth(s, world, project, long_dirs)
    wtruth = read_world_truth(work / "fleet" / WORLD_DIR)
    sc = score_apps(frames, world, wtruth, gts.truth, float(np.nanmax(gts.footprints.t)))
    out["groundtruth_long"] = {
        "drone_hours": s.hours * s.n_drones, "flights": len(long_dirs),
        "frames": len(gts.footprints), "simulate_s": sim_s, "engine_s": eng_s,
        "f1": row(sc), **sc.summary(),
    }  # fmt: skip
    con.print(f"seed {seed}: ground truth, {s.hours * s.n_drones:g} drone-hours: "
              f"{_f1s(row(sc))} ({eng_s:.0f} s engine)")  # fmt: skip
    return out


def _f1s(r: dict[str, float]) -> str:
    return " / ".join(f"{k} {r[k]:.3f}" for k in (*APPS, "hazards_per_event"))


# ------------------------------------------------------------------ speed and plots


def plot_chain(rep: dict[str, Any], path: Path) -> None:
    """F1 against alignment time per frame, per application (the paper's alignment figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import ticker

    chain = rep["chain"]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), sharey=True)
    styles = {"fast": ("C0", "o", "ours"), "fast-no-flow": ("C1", "s", "ours without OF"),
              "ortho-sift": ("C2", "^", "OrthoimageSIFT")}  # fmt: skip
    for ax, app in zip(axes, APPS, strict=True):
        for method, (c, mk, name) in styles.items():
            es = sorted((e for e in chain.values() if e["method"] == method),
                        key=lambda e: e["first"]["align_s_per_frame"])  # fmt: skip
            if es:
                xs = [1e3 * e["first"]["align_s_per_frame"] for e in es]
                ax.plot(xs, [e["first"]["f1"][app] for e in es], marker=mk, color=c, label=name)
                for e in es:
                    ax.annotate(f"{e['scale']:g}", (1e3 * e["first"]["align_s_per_frame"],
                                e["first"]["f1"][app]), fontsize=7, xytext=(3, 3),
                                textcoords="offset points")  # fmt: skip
        d = chain.get("direct")
        if d is not None:
            ax.axhline(d["first"]["f1"][app], color="C3", ls=":", label="DirectGeoRef (~0 ms)")
        ax.axhline(rep["groundtruth_video"]["first"]["f1"][app], color="0.4", ls="--",
                   label="ground-truth source")  # fmt: skip
        ax.set_xscale("log")
        ax.xaxis.set_major_formatter(ticker.FormatStrFormatter("%g"))
        ax.xaxis.set_minor_formatter(ticker.NullFormatter())
        ax.set_xlabel("alignment time per frame (ms, 2 shared cores)")
        ax.set_title(f"{app}" + (" (per sighting)" if app != "spots" else ""))
        ax.set_ylim(-0.02, 1.02)
    axes[0].set_ylabel("F1")
    axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"the whole chain, world seed {rep['world_seed']}, first "
                 f"{rep['video']['grid_flights']} sortie(s): F1 against alignment time "
                 "(numbers: processing scale)", fontsize=10)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_spots(sc: AppScores, title: str, path: Path) -> None:
    """The spots map: matched and unmatched thinned cells over the seen spots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = sc.spots
    fig, ax = plt.subplots(figsize=(8, 8))
    for poly in s["polys"]:
        xs, ys = poly.exterior.xy
        ax.fill(xs, ys, color="0.8", lw=0)
    m = s["matched"]
    ax.scatter(s["cx"][m], s["cy"][m], s=6, c="tab:blue", label="spots cell, matched")
    ax.scatter(s["cx"][~m], s["cy"][~m], s=6, c="tab:red", label="spots cell, unmatched")
    ax.set_aspect("equal")
    ax.set_title(f"{title}: spots F1 {s['f1']:.2f} (grey: spots seen parked >= 120 s)")
    ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ------------------------------------------------------------------ tuning


def tune(seed: int, s: Setup, v: VideoSetup, models: dict[str, Path], work: Path,
         con: Console) -> dict[str, Any]:  # fmt: skip
    """Choose the detectors' operating points on ``seed``: the car minimum that gives the
    best mean of the spots and hazards F1, then the pedestrian minimum that gives the best
    ped_road F1 with it (the fast chain over every sortie; detection runs once, at the
    detectors' default minimum, and each candidate drops the detections below it)."""
    work.mkdir(parents=True, exist_ok=True)
    world = World(WorldParams(seed=seed))
    project = write_programs(world, s, work)
    rp = RunParams(cell_m=s.cell_m, bounds_m=world.bounds_m)
    base = work / "base.duckdb"
    done = work / "base.done"  # a reused --work keeps the video and its detections
    if done.is_file() and done.read_text() == repr((v, sorted(models.items()))):
        dirs = sorted((work / "video" / "flights").iterdir())
    else:
        dirs = render_flights(world, v, work / "video")
        base.unlink(missing_ok=True)
        register_demo_models(base, models)
        run_chain(dirs, FAST, base, work / "base-out",
                  parse_project([("detect.sky", DETECT_ONLY)]), rp, truth_of(dirs)[2])  # fmt: skip
        done.write_text(repr((v, sorted(models.items()))))
    vtruth = read_world_truth(work / "video" / WORLD_DIR)
    truth, now_t, n = truth_of(dirs)

    def score(car: float, ped: float) -> dict[str, float]:
        store = work / f"car{car:g}-ped{ped:g}.duckdb"
        keep_scores_above(base, store, {"car_model": car, "ped_model": ped})
        run = run_chain(dirs, FAST, store, work / f"car{car:g}-ped{ped:g}-out", project, rp, n)
        r = row(score_apps(run.frames, world, vtruth, truth, now_t))
        con.print(f"tune: car >= {car:g}, ped >= {ped:g}: {_f1s(r)}")
        return r

    ped0 = TUNE_PED[len(TUNE_PED) // 2]
    cars = {c: score(c, ped0) for c in TUNE_CAR}
    car = max(TUNE_CAR, key=lambda c: (cars[c]["spots"] + cars[c]["hazards"], -c))
    peds = {p: cars[car] if p == ped0 else score(car, p) for p in TUNE_PED}
    ped = max(TUNE_PED, key=lambda p: (peds[p]["ped_road"], -p))
    return {"world_seed": seed, "frames": n, "chosen": {"car_model": car, "ped_model": ped},
            "car_sweep": {f"{c:g}": r for c, r in cars.items()}, "ped_sweep_at_car":
            {f"{p:g}": r for p, r in peds.items()}}  # fmt: skip


# ------------------------------------------------------------------ main


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="seed 1 only, a small grid, minutes")
    ap.add_argument("--work", type=Path, default=None, help="working folder (default: a temp)")
    ap.add_argument("--seeds", default="0,1", help="world seeds (the tuning seed, then others)")
    ap.add_argument("--report-seed", type=int, default=1, help="the seed the targets read")
    ap.add_argument("--flights", type=int, default=3, help="rendered sorties")
    ap.add_argument("--flight-minutes", type=float, default=1.5, help="minutes per sortie")
    ap.add_argument("--grid-flights", type=int, default=2, help="sorties the grid runs on")
    ap.add_argument("--scales", default="0.25,0.5", help="the grid's processing scales")
    ap.add_argument("--gt-hours", type=float, default=3.0, help="long ground-truth run, hours")
    ap.add_argument("--gt-drones", type=int, default=2, help="long ground-truth run, drones")
    ap.add_argument(
        "--long-hours-other",
        type=float,
        default=0.75,
        help="long ground-truth run of the other seeds, hours (x --gt-drones)",
    )
    ap.add_argument(
        "--budget-s",
        type=float,
        default=3300.0,
        help="skip grid points that would end after this many seconds",
    )
    ap.add_argument("--car-model", type=Path, default=None,
                    help="a car model directory in place of the demo's (e.g. bench/detect.py "
                    "--work DIR's DIR/models/car_0.15_change-aware)")  # fmt: skip
    ap.add_argument(
        "--ped-model",
        type=Path,
        default=None,
        help="a pedestrian model directory in place of the demo's",
    )
    ap.add_argument("--min-scores", default=None,
                    help="CAR,PED: the detectors' operating points in place of MIN_SCORES "
                    "(the values --tune chose for those models)")  # fmt: skip
    ap.add_argument("--tune", action="store_true",
                    help="choose the detectors' operating points on the first seed "
                    "(writes apps_tune.json)")  # fmt: skip
    return ap.parse_args()


def main() -> None:
    args = parse_args()
    con = Console()
    if args.quick:
        seeds, scales = [args.report_seed], [0.25, 0.5]
        v = VideoSetup(flights=2, flight_minutes=1.0)
        s, grid_flights = Setup(hours=0.25, n_drones=1), 1
    else:
        seeds = [int(x) for x in args.seeds.split(",")]
        scales = [float(x) for x in args.scales.split(",")]
        v = VideoSetup(flights=args.flights, flight_minutes=args.flight_minutes)
        s, grid_flights = Setup(hours=args.gt_hours, n_drones=args.gt_drones), args.grid_flights
    if args.report_seed not in seeds:
        raise SystemExit(f"--report-seed {args.report_seed} is not among --seeds {seeds}")
    # The paper's comparison first (the fast method against OrthoimageSIFT), so that a
    # tight time budget drops the other points of the curves.
    grid = [ChainConfig("ortho-sift", sc) for sc in scales]
    grid += [ChainConfig("direct", scales[0])]
    grid += [ChainConfig("fast", sc) for sc in scales]
    grid += [ChainConfig("fast-no-flow", sc) for sc in scales]
    t_start = time.perf_counter()
    models = {k: Path(p) for k, p in demo_models(ROOT / "models").items()}
    for cls, given in (("car", args.car_model), ("pedestrian", args.ped_model)):
        if given is not None:
            models[cls] = given.resolve()
    if args.min_scores is not None:
        car, ped = (float(x) for x in args.min_scores.split(","))
        MIN_SCORES.update({"car_model": car, "ped_model": ped})
    if args.tune:
        with tempfile.TemporaryDirectory(prefix="skyquery-bench-apps-") as tmp:
            res = tune(seeds[0], s, v, models, (args.work or Path(tmp)) / "tune", con)
        res["video"] = asdict(v)
        res["detector_models"] = {k: p.name for k, p in models.items()}
        out = write_results("apps_tune", quick=args.quick, targets=[], **res)
        con.print(f"chosen {res['chosen']}; wrote {out}")
        return
    reps: dict[int, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory(prefix="skyquery-bench-apps-") as tmp:
        base = args.work or Path(tmp)
        deadline = t_start + args.budget_s
        for seed in seeds:  # the chain on the report seed only (seed 0's is apps_tune.json)
            report = seed == args.report_seed
            ss = s if report or args.quick else replace(s, hours=args.long_hours_other)
            reps[seed] = run_seed(seed, grid if report else None, ss, v, grid_flights, models,
                                  base / f"seed{seed}", con, deadline)  # fmt: skip
    total_s = time.perf_counter() - t_start
    rep = reps[args.report_seed]
    fast_sc: AppScores = rep.pop("_fast_scores")
    for r in reps.values():
        r.pop("_fast_scores", None)
    fast_all = rep["chain"][FAST.label]["all"]
    sr = speed_ratio(rep["chain"])

    t = Table(title=f"the whole chain, world seed {args.report_seed} (report), first "
                    f"{grid_flights} sortie(s) of {v.flight_minutes:g} min")  # fmt: skip
    for col in ("config", "align ms/frame", "chain ms/frame", *APPS, "hazards per event"):
        t.add_column(col)
    for k, e in rep["chain"].items():
        f = e["first"]
        t.add_row(k, f"{1e3 * f['align_s_per_frame']:.1f}", f"{1e3 * f['chain_s_per_frame']:.0f}",
                  *(f"{f['f1'][a]:.3f}" for a in (*APPS, "hazards_per_event")))  # fmt: skip
    gv = rep["groundtruth_video"]["first"]["f1"]
    t.add_row("ground-truth source", "-", "-", *(f"{gv[a]:.3f}" for a in (*APPS,
              "hazards_per_event")))  # fmt: skip
    con.print(t)
    per_event = prf(fast_all["hazards_per_event"])
    con.print(f"fast over every sortie ({v.flights} x {v.flight_minutes:g} min): "
              f"spots {prf(fast_all['spots'])}, ped_road {prf(fast_all['ped_road'])}, "
              f"hazards {prf(fast_all['hazards'])} (per event {per_event})")  # fmt: skip
    con.print(f"speed ratio: {sr['ratio']:.1f}x ({sr['note']})")

    targets = [
        target("spots F1 (whole chain, fast)", fast_all["f1"]["spots"], 0.9, "", ">="),
        target("ped_road F1 (whole chain, fast, per sighting)", fast_all["f1"]["ped_road"], 0.8,
               "", ">="),
        target("hazards F1 (whole chain, fast, per sighting)", fast_all["f1"]["hazards"], 0.9,
               "", ">="),
        # Reported beside the per-sighting target; the pass/fail is on per sighting.
        target("hazards F1 (whole chain, fast, per event, reported)",
               fast_all["f1"]["hazards_per_event"], 0.9, "", ">="),
        target("OrthoimageSIFT / fast alignment time at the fast method's best F1"
               + ("" if sr["reached"] else " (ortho-sift never reached it: against its best)"),
               sr["ratio"], 10.0, "x", ">="),
    ]  # fmt: skip
    for x in targets:
        con.print(f"target {x['name']}: {x['value']:.3f} {x['compare']} {x['goal']:g}"
                  f" -> {'met' if x['met'] else 'NOT met'}")  # fmt: skip
    plot_chain(rep, results_path("apps_chain", ".png"))
    plot_spots(fast_sc, f"whole chain (fast), world seed {args.report_seed}",
               results_path("apps", ".png"))  # fmt: skip
    setup = {
        "long_groundtruth": asdict(s), "video": asdict(v), "grid_flights": grid_flights,
        "grid": [c.label for c in grid], "seeds": seeds, "report_seed": args.report_seed,
        "tuning_seed": seeds[0], "world": asdict(replace(WorldParams(), seed=-1)),
        "detector_models": {k: str(p.name) for k, p in models.items()},
        "detector_model_dirs": {k: str(p) for k, p in models.items()},
        "min_scores": dict(MIN_SCORES),
        "drone_hours": {"grid": grid_flights * v.flight_minutes / 60.0,
                        "fast_chain": v.flights * v.flight_minutes / 60.0,
                        "groundtruth_long": s.hours * s.n_drones},
    }  # fmt: skip
    out = write_results(
        "apps", quick=args.quick, targets=targets, setup=setup, speed_ratio=sr,
        seeds={str(k): r for k, r in reps.items()}, total_s=total_s,
    )  # fmt: skip
    con.print(f"wrote {out} ({total_s:.0f} s)")


if __name__ == "__main__":
    main()
