"""Claim: detections of a 10-minute 1080p flight over a busy street (about 50 objects in
view) stream through detection into the store with peak memory under 2 GB.

The flight: 10 minutes at 1920 x 1080 and 5 frames/s (3000 frames) over a generated 600 m
city (world seed 11, flight seed 5), looping over its middle (the route bench/detect.py
flies), with ``N_PEDESTRIANS`` walkers and ``N_CARS`` driving cars besides the parked cars
of its lots. The objects in view are counted from the simulator's ground truth
(``groundtruth/objects.csv``: every object whose box reaches into the image), per frame,
and also with the object's centre inside the image (through the true poses): with the
900 walkers of bench/detect.py about 40 were in view, so the walkers are doubled.

The models: a pedestrian and a car model, trained for ``TRAIN_S`` seconds each on one torch
thread, on the first (and only) minute of another flight (960 x 540, world seed 17, flight
seed 2), with the fast aligner's poses. Their quality is not the claim; they are there so
that detection writes a realistic number of rows.

Through the CLI, as a user would: ``skyquery align FLIGHT --store DB`` (ingests the flight,
writes the estimated poses), ``skyquery detect register NAME MODEL_DIR --store DB`` and
``skyquery detect run FLIGHT_ID --model NAME --store DB`` (its defaults: batches of 8,
2 threads) in a subprocess of its own. Its peak resident memory is the ``ru_maxrss`` that
``os.wait4`` reports when it is reaped (the child alone; it is forked from a bare launcher,
see :data:`_LAUNCHER`, as a child of this 1.4 GiB bench would report at least the bench's
RSS); its RSS over time is sampled from ``/proc/PID/status`` every ``SAMPLE_S`` seconds for
the plot. Per run: frames, rows of the store's detections table (all, and those scoring at
least 0.5: the CLI keeps every peak over 0.05), wall seconds of the process (start-up and
the store write included) and frames/s.

The baseline: what a naive pipeline does, the same detection in the same process shape
(open the store, load the model, read the poses, detect, write the detections) but with
every frame decoded into a list first (``--naive-child``, its own subprocess, so that its
``ru_maxrss`` is its own). It needs about 6 MiB per 1080p frame, some 18 GiB at
10 minutes, so it runs only on flights of ``SHORT_S`` seconds (same world, route and seeds),
beside the streaming run on the same flights, both with the pedestrian model, to show how
each peak grows with the flight's length (the naive one by a decoded frame, ~6 MiB, a frame).

Targets: the streaming peak RSS of the 10-minute run under 2048 MiB, for each model.

Usage: ``python bench/detect_memory.py [--quick] [--work DIR]`` (``--quick``: a 1-minute
flight, short flights of 15 and 30 s; ``--work``: keep the flights, stores and models there
and reuse them). Writes bench/results/detect_memory.json and detect_memory.png.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import numpy.typing as npt
from rich.console import Console
from rich.table import Table

from _common import results_path, target, write_results
from skyquery.sim.agents import AgentsParams
from skyquery.sim.drone import Route
from skyquery.sim.scenario import DEFAULT_START_T, ScenarioParams, run_flight
from skyquery.sim.world import World, WorldParams

#: The loop over the middle of a generated 600 m city that bench/detect.py flies.
CITY_ROUTE = Route(
    np.array([[-90.0, -50.0], [90.0, -50.0], [90.0, -15.0], [-90.0, -15.0]]), loop=True
)
WORLD_SEED, FLIGHT_SEED = 11, 5
TRAIN_WORLD_SEED, TRAIN_FLIGHT_SEED = 17, 2
#: 900 walkers (bench/detect.py's) gave 40 objects in view; 1800 give about 50.
N_PEDESTRIANS, N_CARS = 1800, 80
FPS = 5.0
CLASSES = ("pedestrian", "car")
TRAIN_S = 60.0
#: ``skyquery detect run``'s defaults.
BATCH, THREADS = 8, 2
SAMPLE_S = 0.2
LIMIT_MIB = 2048.0
MAIN_S, SHORT_S = 600.0, (30.0, 60.0)
QUICK_MAIN_S, QUICK_SHORT_S = 60.0, (15.0, 30.0)
SKYQUERY = str(Path(sys.executable).with_name("skyquery"))


def vm_rss_kib(status: str) -> int | None:
    """The ``VmRSS`` of a ``/proc/PID/status`` text, in KiB (None when it has none: a
    process that has exited and not been reaped yet)."""
    for line in status.splitlines():
        if line.startswith("VmRSS:"):
            value, unit = line.split()[1:3]
            if unit != "kB":
                raise ValueError(f"expected VmRSS in kB, got {line!r}")
            return int(value)
    return None


def objects_in_view(
    frame_idx: npt.NDArray[np.int64],
    cls: npt.NDArray[Any],
    n_frames: int,
    keep: npt.NDArray[np.bool_] | None = None,
) -> dict[str, float]:
    """Mean objects per frame, in all and by class, over ``n_frames`` frames (a frame with
    no row counts as none); ``keep`` selects the rows that count."""
    if n_frames < 1:
        raise ValueError(f"expected n_frames >= 1, got {n_frames}")
    m = np.ones(len(frame_idx), bool) if keep is None else np.asarray(keep, bool)
    per = np.bincount(frame_idx[m], minlength=n_frames)
    out = {"mean": float(per.mean()), "min": float(per.min()), "max": float(per.max())}
    for c in sorted(set(cls[m].tolist())):
        out[f"mean_{c}"] = float(np.count_nonzero(cls[m] == c) / n_frames)
    return out


def make_flight(
    out: Path, seconds: float, *, scale: float = 1.0, world_seed: int = WORLD_SEED,
    seed: int = FLIGHT_SEED,
) -> Path:  # fmt: skip
    """A busy flight (1920 x 1080 at ``scale`` 1) over a 600 m city; reused when there."""
    if (out / "flight.json").is_file():
        return out
    params = ScenarioParams(
        seed=seed, minutes=seconds / 60.0, fps=FPS, camera_scale=scale, start_t=DEFAULT_START_T,
        flight_id=out.name,
        agents=AgentsParams(seed=seed, n_pedestrians=N_PEDESTRIANS, n_moving_cars=N_CARS),
    )  # fmt: skip
    world = World(WorldParams(seed=world_seed, size_m=(600.0, 600.0)))
    run_flight(world, CITY_ROUTE, params, out)
    return out


def count_in_view(flight: Path) -> dict[str, Any]:
    """Objects in view per frame: any part of the box in the image, and the centre in it."""
    from skyquery.detect.data import true_cameras
    from skyquery.flight.groundtruth import groundtruth_dir, read_objects
    from skyquery.flight.io import read_flight_dir

    fd = read_flight_dir(flight)
    o = read_objects(groundtruth_dir(flight))
    cams = true_cameras(flight, fd.flight.camera)
    w, h = fd.flight.camera.width_px, fd.flight.camera.height_px
    inside = np.zeros(len(o), bool)
    for f in np.unique(o.frame_idx):
        m = o.frame_idx == f
        uv = cams[int(f)].ground_to_pixel(np.column_stack([o.x_m[m], o.y_m[m]]))
        inside[m] = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    n = len(cams)
    return {
        "frames": n,
        "size_px": [w, h],
        "box_in_image": objects_in_view(o.frame_idx, o.cls, n),
        "centre_in_image": objects_in_view(o.frame_idx, o.cls, n, inside),
    }


def train_models(work: Path, con: Console) -> dict[str, Path]:
    """A pedestrian and a car model from one minute of another flight; reused when there."""
    from skyquery.detect.registry import ModelDirError, read_model_info
    from skyquery.detect.train import TrainParams, flight_poses, flight_samples, train

    dirs = {c: work / f"model-{c}" for c in CLASSES}
    todo = []
    for c, d in dirs.items():
        try:
            read_model_info(d)
        except ModelDirError:
            todo.append(c)
    if not todo:
        return dirs
    flight = make_flight(work / "train-60s", 60.0, scale=0.5, world_seed=TRAIN_WORLD_SEED,
                         seed=TRAIN_FLIGHT_SEED)  # fmt: skip
    H_of = flight_poses(flight, "fast")
    for c in todo:
        p = TrainParams(cls=c, epochs=20, max_frames=60, time_limit_s=TRAIN_S, threads=1)
        r = train(flight_samples(flight, p, H_of=H_of), p, dirs[c])
        con.print(f"trained {c}: validation AP {r.best_ap:.2f} in {r.seconds:.0f} s")
    return dirs


def model_metrics(models: dict[str, Path]) -> dict[str, dict[str, Any]]:
    """Each model's best validation AP and training seconds (from its model.json)."""
    from skyquery.detect.registry import read_model_info

    out = {}
    for c, d in models.items():
        m = read_model_info(d).metrics
        out[c] = {k: m.get(k) for k in ("best_val_ap", "train_seconds", "steps", "train_frames")}
    return out


def _sample_rss(pid: int, stop: threading.Event, t0: float, out: list[tuple[float, float]]) -> None:
    """Append ``(seconds, RSS MiB)`` of ``pid`` every :data:`SAMPLE_S` until ``stop``."""
    path = f"/proc/{pid}/status"
    while not stop.is_set():
        try:
            with open(path) as f:
                kib = vm_rss_kib(f.read())
        except (FileNotFoundError, ProcessLookupError):
            kib = None
        if kib is not None:
            out.append((time.perf_counter() - t0, kib / 1024.0))
        stop.wait(SAMPLE_S)


#: Forks and execs the measured command, reaps it with ``os.wait4`` and prints its pid, then
#: its exit code, ``ru_maxrss`` (KiB) and wall seconds. A process started straight from
#: this bench would not do: ``exec`` records the high-water RSS of the memory it replaces,
#: the forked copy of its parent's, so the child's ``ru_maxrss`` would start from the bench's
#: own 1.4 GiB (torch, the trained models). The launcher is a bare Python of ~10 MiB.
_LAUNCHER = """
import os, sys, time
log, cmd = sys.argv[1], sys.argv[2:]
t0 = time.perf_counter()
pid = os.fork()
if pid == 0:
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    try:
        os.execvp(cmd[0], cmd)
    finally:
        os._exit(127)
print(pid, flush=True)
_, status, usage = os.wait4(pid, 0)
print(os.waitstatus_to_exitcode(status), usage.ru_maxrss, time.perf_counter() - t0, flush=True)
"""


def measure(cmd: list[str], log: Path) -> dict[str, Any]:
    """Run ``cmd``; its wall seconds, its peak RSS (``ru_maxrss``) and its RSS over time."""
    samples: list[tuple[float, float]] = []
    stop = threading.Event()
    launcher = [sys.executable, "-I", "-S", "-c", _LAUNCHER, str(log), *cmd]
    with subprocess.Popen(launcher, stdout=subprocess.PIPE, text=True) as proc:
        assert proc.stdout is not None
        pid = int(proc.stdout.readline())
        t0 = time.perf_counter()
        th = threading.Thread(target=_sample_rss, args=(pid, stop, t0, samples), daemon=True)
        th.start()
        last = proc.stdout.readline().split()
        stop.set()
        th.join()
    if proc.returncode != 0 or len(last) != 3:
        raise SystemExit(f"the launcher of {' '.join(cmd)} failed (exit {proc.returncode})")
    rc, maxrss_kib, wall = int(last[0]), int(last[1]), float(last[2])
    if rc != 0:
        tail = "\n".join(log.read_text().splitlines()[-15:])
        raise SystemExit(f"{' '.join(cmd)} exited {rc}:\n{tail}")
    return {
        "wall_s": wall,
        # Linux reports ru_maxrss in KiB.
        "peak_mib": maxrss_kib / 1024.0,
        # A cross-check: the highest VmRSS sampled (it misses peaks between samples).
        "peak_sampled_mib": max((m for _, m in samples), default=float("nan")),
        "rss_t_s": [round(t, 2) for t, _ in samples],
        "rss_mib": [round(m, 1) for _, m in samples],
    }


def cli(*args: str | Path, log: Path) -> None:
    """Run ``skyquery ARGS`` (a set-up step, not measured)."""
    r = subprocess.run([SKYQUERY, *map(str, args)], capture_output=True, text=True)
    log.write_text(r.stdout + r.stderr)
    if r.returncode != 0:
        raise SystemExit(f"skyquery {' '.join(map(str, args))} exited {r.returncode}:\n"
                         f"{r.stderr[-2000:]}")  # fmt: skip


def prepare_store(flight: Path, models: dict[str, Path], work: Path) -> Path:
    """A store of its own for ``flight``: aligned and both models registered (reused)."""
    db = work / f"{flight.name}.duckdb"
    done = work / f"{flight.name}.ready"
    if done.is_file() and db.is_file():
        return db
    db.unlink(missing_ok=True)
    t0 = time.perf_counter()
    cli("align", flight, "--store", db, "--out", work / f"{flight.name}-align",
        log=work / f"{flight.name}-align.log")  # fmt: skip
    for c, d in models.items():
        cli("detect", "register", f"{c}_model", d, "--store", db, log=work / "register.log")
    done.write_text(f"{time.perf_counter() - t0:.1f}\n")
    return db


def store_counts(db: Path, flight_id: str, model: str) -> dict[str, int]:
    """Aligned frames, and a model's detections (all, and those scoring 0.5 or more), as
    the store holds them."""
    from skyquery.store import Catalog

    with Catalog.open(db, read_only=True) as cat:
        frames = len(cat.get_frames(flight_id).frame_idx)
        n, n_half = (
            cat.query(
                "SELECT count(*), count(*) FILTER (WHERE score >= 0.5) FROM detections "
                "WHERE flight_id = ? AND model = ?",
                [flight_id, model],
            )
            .to_pylist()[0]
            .values()
        )
    return {"frames": frames, "detections": int(n), "detections_score_0_5": int(n_half)}


def detect_once(db: Path, flight_id: str, cls: str, naive: bool, work: Path) -> dict[str, Any]:
    """One measured detection run (the CLI's, or the naive child) into the store."""
    model = f"{cls}_model"
    opts = ["--model", model, "--store", str(db), "--batch", str(BATCH),
            "--threads", str(THREADS)]  # fmt: skip
    if naive:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--naive-child", flight_id, *opts]
    else:
        cmd = [SKYQUERY, "detect", "run", flight_id, *opts]
    kind = "naive" if naive else "streaming"
    r = measure(cmd, work / f"{flight_id}-{cls}-{kind}.log")
    counts = store_counts(db, flight_id, model)
    return {
        "flight_id": flight_id,
        "cls": cls,
        "kind": kind,
        **counts,
        "frames_per_s": counts["frames"] / r["wall_s"],
        **r,
    }


def naive_child(argv: list[str]) -> None:
    """``detect run`` as a naive pipeline writes it: decode every frame first, then detect."""
    ap = argparse.ArgumentParser(prog="detect_memory.py --naive-child")
    ap.add_argument("flight")
    ap.add_argument("--model", required=True)
    ap.add_argument("--store", type=Path, required=True)
    ap.add_argument("--batch", type=int, default=BATCH)
    ap.add_argument("--threads", type=int, default=THREADS)
    a = ap.parse_args(argv)
    from skyquery.detect.data import homographies
    from skyquery.detect.infer import detect_frames, load_detector, store_columns
    from skyquery.flight import read_flight_dir
    from skyquery.flight.video import open_frames
    from skyquery.pipeline.context import flight_dir
    from skyquery.store import Catalog
    from skyquery.store.models import model_dir

    with Catalog.open(a.store) as cat:
        det = load_detector(model_dir(cat, a.model), threads=a.threads)
        det.name = a.model
        frames = cat.get_frames(a.flight)
        d = flight_dir(cat, a.flight)
        if d is None:
            raise SystemExit(f"no video for flight {a.flight!r}")
        fd = read_flight_dir(d)
        H_of = homographies(fd, frames)
        nan = np.full((3, 3), np.nan)
        with open_frames(fd.media_path, fps=fd.flight.fps or None) as src:
            decoded = [
                (fr.frame_idx, fd.flight.start_t + fr.t_s, fr.image, H_of.get(fr.frame_idx, nan))
                for fr in src.iter_frames()
            ]
        cols = detect_frames(det, decoded, batch_size=a.batch)
        cat.put_detections(a.flight, store_columns(cols), model=a.model)
    print(f"{len(cols['score'])} detections in {len(decoded)} frames, all decoded first")


def plot(main_runs: list[dict[str, Any]], short: list[dict[str, Any]], main_s: float,
         path: Path) -> None:  # fmt: skip
    """RSS over time of the long runs; peak RSS against the flight's length, both ways."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5))
    for k, r in enumerate(main_runs):
        a.plot(r["rss_t_s"], r["rss_mib"], color=f"C{k}",
               label=f"{r['cls']} (peak {r['peak_mib']:.0f} MiB)")  # fmt: skip
    a.axhline(LIMIT_MIB, color="red", ls="--", label="2 GB")
    a.set_xlabel("seconds since the process started")
    a.set_ylabel("RSS (MiB)")
    a.set_ylim(0, max(LIMIT_MIB * 1.15, *(r["peak_mib"] * 1.05 for r in main_runs)))
    a.set_title(f"skyquery detect run, {main_s / 60:g} min at 1080p ({main_runs[0]['frames']} "
                "frames)")  # fmt: skip
    a.legend(fontsize=8, loc="upper left")
    ped = [*short, *(r for r in main_runs if r["cls"] == CLASSES[0] and r not in short)]
    for kind, style in (("streaming", "o-"), ("naive", "s-")):
        pts = sorted((r["length_s"], r["peak_mib"]) for r in ped if r["kind"] == kind)
        b.plot(*zip(*pts, strict=True), style, color="C0" if kind == "streaming" else "C1",
               label=f"{kind} (pedestrian model, measured)")  # fmt: skip
    # The naive line carried on to the long flight (not run: it would not fit in memory).
    (s0, p0), (s1, p1) = pts[0], pts[-1]
    far = p1 + (p1 - p0) / (s1 - s0) * (main_s - s1)
    what = f"naive, extrapolated ({far / 1024:.1f} GiB at {main_s:g} s; not run)"
    b.plot([s1, main_s], [p1, far], ":", color="C1", label=what)
    b.axhline(LIMIT_MIB, color="red", ls="--", label="2 GB")
    b.set_xlabel("flight length (s, 1080p at 5 frames/s)")
    b.set_ylabel("peak RSS (MiB)")
    b.set_ylim(0, LIMIT_MIB * 1.6)
    b.set_title("peak RSS: frames streamed vs all decoded first")
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _timed(done: bool, step: Any, *args: Any) -> tuple[Any, float | None]:
    """``step(*args)`` and its seconds; None as the seconds when its output was ``done``
    before (an earlier run left it in --work)."""
    t0 = time.perf_counter()
    out = step(*args)
    return out, None if done else time.perf_counter() - t0


def run(work: Path, quick: bool, con: Console) -> None:
    main_s, short_s = (QUICK_MAIN_S, QUICK_SHORT_S) if quick else (MAIN_S, SHORT_S)
    there = all((work / f"model-{c}" / "model.json").is_file() for c in CLASSES)
    models, train_s = _timed(there, train_models, work, con)
    lengths = sorted({main_s, *short_s})
    flights, views, setup_s, dbs = {}, {}, {}, {}
    for s in lengths:
        d = work / f"mem-{s:g}s"
        flights[s], sim_s = _timed((d / "flight.json").is_file(), make_flight, d, s)
        ready = (work / f"{d.name}.ready").is_file()
        dbs[s], align_s = _timed(ready, prepare_store, flights[s], models, work)
        views[s] = count_in_view(flights[s])
        setup_s[s] = {"simulate_s": sim_s, "align_register_s": align_s}
        took = [f"{what} in {x:.0f} s" for what, x in (("simulated", sim_s), ("aligned", align_s))
                if x is not None]  # fmt: skip
        con.print(f"{s:g} s flight: {views[s]['box_in_image']['mean']:.1f} objects in view "
                  f"({', '.join(took) or 'reused'})")  # fmt: skip
    main_runs, short_runs = [], []
    for c in CLASSES:
        r = detect_once(dbs[main_s], flights[main_s].name, c, False, work)
        con.print(f"{c} {main_s:g} s streaming: peak {r['peak_mib']:.0f} MiB, "
                  f"{r['frames_per_s']:.2f} frames/s")  # fmt: skip
        main_runs.append({**r, "length_s": main_s})
    for s in short_s:
        for naive in (False, True):
            if s == main_s and not naive:
                r = next(m for m in main_runs if m["cls"] == CLASSES[0])
            else:
                r = detect_once(dbs[s], flights[s].name, CLASSES[0], naive, work)
            short_runs.append({**r, "length_s": s})
            con.print(f"{s:g} s {r['kind']}: peak {r['peak_mib']:.0f} MiB")
    show(main_runs, short_runs, con)
    naive_pts = sorted((r["length_s"], r["peak_mib"]) for r in short_runs if r["kind"] == "naive")
    (s0, p0), (s1, p1) = naive_pts[0], naive_pts[-1]
    slope = (p1 - p0) / (s1 - s0)
    targets = [
        target(
            f"streaming peak RSS, {main_s / 60:g}-minute 1080p flight, {r['cls']} model",
            r["peak_mib"],
            LIMIT_MIB,
            "MiB",
        )
        for r in main_runs
    ]
    out = write_results(
        "detect_memory",
        quick=quick,
        targets=targets,
        flight={
            "length_s": main_s,
            "fps": FPS,
            "world_seed": WORLD_SEED,
            "flight_seed": FLIGHT_SEED,
            "n_pedestrians": N_PEDESTRIANS,
            "n_moving_cars": N_CARS,
        },
        objects_in_view={f"{s:g}s": views[s] for s in lengths},
        detect_options={"batch": BATCH, "threads": THREADS, "rss_sample_s": SAMPLE_S},
        train_s=train_s,
        models=model_metrics(models),
        setup_s={f"{s:g}s": setup_s[s] for s in lengths},
        runs=main_runs,
        short_runs=short_runs,
        # Not measured: the naive peaks' growth per second, carried to the long flight.
        naive_mib_per_s=slope,
        naive_extrapolated_mib=p1 + slope * (main_s - s1),
        peak_by_length_mib={
            f"{r['length_s']:g}s {r['cls']} {r['kind']}": r["peak_mib"]
            for r in [*main_runs, *short_runs]
        },
    )
    plot(main_runs, short_runs, main_s, results_path("detect_memory", ".png"))
    for g in targets:
        con.print(f"target {g['name']}: {g['value']:.0f} {g['compare']} {g['goal']:g} "
                  f"-> {'met' if g['met'] else 'NOT met'}")  # fmt: skip
    con.print(f"wrote {out}")


def show(main_runs: list[dict[str, Any]], short_runs: list[dict[str, Any]], con: Console) -> None:
    t = Table(title="skyquery detect run: peak RSS (ru_maxrss of the process)")
    for col in ("flight s", "model", "kind", "frames", "detections", "score >= 0.5", "wall s",
                "frames/s", "peak MiB"):  # fmt: skip
        t.add_column(col)
    for r in [*main_runs, *(s for s in short_runs if s not in main_runs)]:
        t.add_row(f"{r['length_s']:g}", r["cls"], r["kind"], str(r["frames"]),
                  str(r["detections"]), str(r["detections_score_0_5"]), f"{r['wall_s']:.0f}",
                  f"{r['frames_per_s']:.2f}", f"{r['peak_mib']:.0f}")  # fmt: skip
    con.print(t)


def main() -> None:
    if sys.argv[1:2] == ["--naive-child"]:
        naive_child(sys.argv[2:])
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 1-minute flight")
    ap.add_argument("--work", type=Path, help="keep (and reuse) flights, stores, models here")
    args = ap.parse_args()
    con = Console()
    if args.work is not None:
        args.work.mkdir(parents=True, exist_ok=True)
        run(args.work, args.quick, con)
        return
    with tempfile.TemporaryDirectory(prefix="skyquery-bench-detect-memory-") as tmp:
        run(Path(tmp), args.quick, con)


if __name__ == "__main__":
    main()
