"""Claim: change-aware detection beats single-frame and classical detection, fast, held out.

Training flights fly world seed 7 (``examples/worlds/city_small.json``, flight seed 1) and
two generated worlds with dense car parks (seeds 17 and 3, flight seeds 2 and 3), and the
orthophoto world of OpenDroneMap's Toledo mosaic (flight seed 6; stalls on its empty
pavement, its baked-in cars given to training as ignore zones; see ``_detect_worlds``); the
reported flights fly another world (seed 11) with another flight seed (5), and the
orthophoto world of Aukerman park's real car park (the cars baked into the photo masked out
of the scoring), so nothing is tuned on what is reported. All flights are rendered at 960 x
540 (ground sampling about 0.077 m/px at the paper's 60 m) with a busy street
(``N_PEDESTRIANS`` walkers, ``N_CARS`` driving cars, the parked cars of the lots). Every
flight, training and held-out, is aligned with the fast aligner, and its stacks are warped
with those *estimated* poses.

Detectors, per class (pedestrian, car) and per processing resolution (two each):
change-aware (9 channels), single-frame (the same network on I_j alone, trained the same
way), and classical background subtraction (no training). Scoring: AP with a hit within
1 m of a true centre; a detection's centre is placed on the ground through the frame's true
pose (so the score measures the detector, not the aligner's few metres of absolute error);
truths whose centre is outside the image are ignored. Split: moving (true speed over
0.3 m/s) and stopped objects, each scored with the other kind ignored.

Long-term frame I_k: measured both ways on a second held-out flight over the same ground
one hour later (same agents: the parked cars stay), with I_k from the same flight vs from
the earlier flight's frames.

Speed: frames per second of stacking (warping), the network and peak finding on frames
upscaled to 1920 x 1080, two threads, on ONNX Runtime (the default backend); the best
pedestrian model is also timed on torch beside it.

Real imagery: the car model, single-frame, on the Stanford Drone Dataset's
``nexus/video5/reference.jpg`` (0.045 m/px); precision and recall against the car boxes of
frame 500 with ``lost`` = 0, a hit within 1 m of a box centre; no tuning on it.

Usage: ``python bench/detect.py [--quick]``. Writes bench/results/detect.json and detect.png.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _detect_general_run as general_run
from _common import results_path, target, write_results
from _detect_worlds import (
    AUK_ROUTE,
    CITY_ROUTE,
    DENSE_TRAIN_WORLDS,
    TOL_ROUTE,
    aukerman_world,
    baked_mask,
    dense_world,
    toledo_world,
    toledo_zones_m,
)
from skyquery.align.run import align_flight, align_params
from skyquery.detect.baselines import background_model
from skyquery.detect.data import flight_frames, homographies, true_cameras
from skyquery.detect.evaluate import centre_ap
from skyquery.detect.infer import (
    PeakParams,
    detect_flight,
    detect_frames,
    detect_image,
    load_detector,
)
from skyquery.detect.stack import FrameStacker, LongTermMemory, gsd_m
from skyquery.detect.train import Sample, TrainParams, collect, train
from skyquery.flight.groundtruth import groundtruth_dir, read_objects
from skyquery.flight.io import read_flight_dir
from skyquery.sim.agents import AgentsParams
from skyquery.sim.drone import Route
from skyquery.sim.scenario import DEFAULT_START_T, ScenarioParams, run_flight
from skyquery.sim.world import World, WorldParams
from skyquery.sim.worldfile import load_world

ROOT = Path(__file__).resolve().parents[1]
SDD = ROOT.parent / "shared" / "data" / "tracking" / "sdd" / "nexus" / "video5"
SDD_M_PER_PX = 0.045
N_PEDESTRIANS, N_CARS = 900, 80
TRAIN_WORLD, TEST_WORLD = 7, 11
#: Processing resolutions (m/px) per class.
RESOLUTIONS = {"pedestrian": (0.08, 0.12), "car": (0.15, 0.25)}
MOVING_MPS = 0.3
TIMING_REPEATS = 3
GP_NOTE = "torchvision, from scratch, in .venv-tv, 3x our training time (bench/_detect_general.py)"


def make_flight(
    out: Path, world: World, seed: int, minutes: float, start_t: float, route: Route = CITY_ROUTE
) -> Path:
    """Render one busy flight (960 x 540, 5 frames/s)."""
    params = ScenarioParams(
        seed=seed, minutes=minutes, fps=5.0, camera_scale=0.5, start_t=start_t,
        agents=AgentsParams(seed=seed, n_pedestrians=N_PEDESTRIANS, n_moving_cars=N_CARS),
    )  # fmt: skip
    run_flight(world, route, params, out)
    return out


def aligned(flight: Path) -> dict[int, np.ndarray]:
    """The fast aligner's H_img_to_world per frame."""
    fd = read_flight_dir(flight)
    return homographies(fd, align_flight(fd, "fast", align_params("fast", 0.5)).table)


def truth_table(flight: Path) -> dict[str, np.ndarray]:
    """True objects per frame with a moving flag and an in-image flag."""
    fd = read_flight_dir(flight)
    o = read_objects(groundtruth_dir(flight))
    cams = true_cameras(flight, fd.flight.camera)
    speed = np.zeros(len(o))
    order = np.lexsort((o.frame_idx, o.object_id))
    oid, fi = o.object_id[order], o.frame_idx[order]
    same = oid[1:] == oid[:-1]
    d = np.hypot(np.diff(o.x_m[order]), np.diff(o.y_m[order])) / np.maximum(np.diff(fi), 1)
    v = np.where(same, d * fd.flight.fps, np.nan)
    sp = np.concatenate([[np.nan], v])
    sp = np.where(np.isnan(sp), np.concatenate([v, [np.nan]]), sp)
    speed[order] = np.nan_to_num(sp, nan=0.0)
    w, h = fd.flight.camera.width_px, fd.flight.camera.height_px
    inside = np.zeros(len(o), bool)
    for f in np.unique(o.frame_idx):
        m = o.frame_idx == f
        uv = cams[int(f)].ground_to_pixel(np.column_stack([o.x_m[m], o.y_m[m]]))
        inside[m] = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    return {
        "frame_idx": o.frame_idx, "cls": o.cls, "xy": np.column_stack([o.x_m, o.y_m]),
        "moving": speed > MOVING_MPS, "inside": inside,
    }  # fmt: skip


def score(
    cols: dict[str, Any],
    truth: dict[str, np.ndarray],
    flight: Path,
    cls: str,
    masked: Any = None,
) -> dict[str, float]:
    """AP (1 m) overall, moving and stopped; detection centres through the true poses.

    ``masked`` maps (N, 2) ground points to True where the scoring ignores them (the cars
    baked into an orthophoto): detections there are dropped, truths there ignored.
    """  # fmt: skip
    fd = read_flight_dir(flight)
    cams = true_cameras(flight, fd.flight.camera)
    cx = (cols["xmin_px"] + cols["xmax_px"]) / 2
    cy = (cols["ymin_px"] + cols["ymax_px"]) / 2
    xy = np.full((len(cx), 2), np.nan)
    for f in np.unique(cols["frame_idx"]):
        m = cols["frame_idx"] == f
        xy[m] = cams[int(f)].pixel_to_ground(np.column_stack([cx[m], cy[m]]))
    frames = np.unique(cols["frame_idx"]) if len(cx) else np.zeros(0, np.int64)
    t = {
        k: v[(truth["cls"] == cls) & np.isin(truth["frame_idx"], frames)] for k, v in truth.items()
    }
    keep = np.ones(len(xy), bool) if masked is None else ~masked(xy)
    det_fi, det_s, xy = cols["frame_idx"][keep], cols["score"][keep], xy[keep]
    t_masked = np.zeros(len(t["cls"]), bool) if masked is None else masked(t["xy"])
    out = {}
    for split, extra_ignore in (
        ("all", np.zeros(len(t["cls"]), bool)), ("moving", ~t["moving"]), ("stopped", t["moving"]),
    ):  # fmt: skip
        r = centre_ap(
            det_fi, xy, det_s, t["frame_idx"], t["xy"],
            ignore=~t["inside"] | extra_ignore | t_masked,
        )  # fmt: skip
        out[f"ap_{split}"] = round(r.ap, 4)
        out[f"n_{split}"] = r.n_truth
    return out


def general_row(
    cls: str,
    flights: dict[str, Path],
    train_names: list[str],
    truth: dict[str, dict[str, np.ndarray]],
    H: dict[str, dict[int, np.ndarray]],
    work: Path,
    budget_s: float,
    quick: bool,
) -> dict[str, Any]:
    """Train, run and time the general-purpose detector (torchvision, in .venv-tv)."""
    gw = work / "general"
    gw.mkdir(parents=True, exist_ok=True)
    zones = {"train_ortho": zones_px(flights["train_ortho"], toledo_zones_m())} if (
        "train_ortho" in train_names) else {}  # fmt: skip
    data = general_run.training_npz(
        {k: flights[k] for k in train_names}, cls, gw / f"{cls}_train.npz",
        max_frames=60 if quick else 150, zones=zones,
    )  # fmt: skip
    t0 = time.perf_counter()
    tr = general_run.train(data, gw / f"{cls}_model", budget_s)
    train_s = time.perf_counter() - t0
    cols = general_run.detect(gw / f"{cls}_model", flights["test"], cls, gw)
    sc: dict[str, Any] = score(cols, truth["test"], flights["test"], cls)
    if cls == "car" and "test_ortho" in flights:
        co = general_run.detect(gw / f"{cls}_model", flights["test_ortho"], cls, gw)
        so = score(co, truth["test_ortho"], flights["test_ortho"], cls, baked_mask)
        sc |= {f"ortho_{k}": v for k, v in so.items()}
    fps = general_run.fps_1080p(gw / f"{cls}_model", flights["test"], cls, gw, n=8)
    fd = read_flight_dir(flights["test"])
    H0 = H["test"][min(H["test"])]
    native = gsd_m(H0, fd.flight.camera.width_px, fd.flight.camera.height_px)
    row: dict[str, Any] = {
        "cls": cls, "m_per_px": round(native, 3), "kind": "general-purpose", **sc,
        "arch": tr["model"], "params": tr["params"], "steps": tr["steps"],
        "val_ap": tr["best_val_ap"], "train_s": round(tr["train_seconds"], 1),
        "train_wall_s": round(train_s, 1), "budget_s": budget_s,
        "flight_detect_s": round(float(cols["seconds"]), 1),
        "fps_1080p": round(fps, 2), "ms_per_frame_1080p": round(1000 / fps, 1),
    }  # fmt: skip
    row["ap_heldout"] = min(row["ap_all"], row.get("ortho_ap_all", row["ap_all"]))
    return row


def zones_px(flight: Path, zones_m: np.ndarray) -> dict[int, np.ndarray]:
    """Ignore zones (local x, y, radius in metres) in each frame's pixels (true poses)."""
    fd = read_flight_dir(flight)
    out = {}
    for f, cam in true_cameras(flight, fd.flight.camera).items():
        uv = cam.ground_to_pixel(zones_m[:, :2])
        m_per_px = gsd_m(cam.H_img_to_world(), fd.flight.camera.width_px,
                         fd.flight.camera.height_px)  # fmt: skip
        out[f] = np.column_stack([uv, zones_m[:, 2] / m_per_px])
    return out


def fps_of(det: Any, frames: list[tuple[int, float, np.ndarray, np.ndarray]]) -> float:
    """Frames per second of stacking, the network and peaks over in-memory frames.

    The best of :data:`TIMING_REPEATS` passes (each a fresh stacker): on a shared machine
    the other passes measure the neighbours as much as the detector.
    """
    best = np.inf
    for _ in range(TIMING_REPEATS):
        t0 = time.perf_counter()
        detect_frames(det, frames, batch_size=4)
        best = min(best, time.perf_counter() - t0)
    return len(frames) / best


def hd_frames(flight: Path, H_of: dict[int, np.ndarray], n: int) -> list[Any]:
    """``n`` frames of a flight upscaled to 1920 x 1080 (poses scaled to match)."""
    fd = read_flight_dir(flight)
    out = []
    S = np.diag([0.5, 0.5, 1.0])
    for fi, t, img, H in flight_frames(fd, H_of):
        out.append((fi, t, cv2.resize(img, (1920, 1080)), H @ S))
        if len(out) == n:
            break
    return out


def backend_fps(model_dir: Path, frames: list[Any]) -> dict[str, float]:
    """Frames per second of the same model on each backend (ONNX Runtime is the default)."""
    return {
        b: round(fps_of(load_detector(model_dir, threads=2, backend=b), frames), 2)
        for b in ("onnxruntime", "torch")
    }


def sdd_check(model_dir: Path) -> dict[str, Any] | None:
    """Precision and recall of the car model on the real SDD picture (frame 500 boxes)."""
    if not (SDD / "reference.jpg").is_file():
        return None
    img = cv2.imread(str(SDD / "reference.jpg"))
    rows = [line.split() for line in (SDD / "annotations.txt").read_text().splitlines()]
    cars = np.array(
        [
            [float(v) for v in r[1:5]]
            for r in rows
            if r[5] == "500" and r[6] == "0" and r[9] == '"Car"'
        ]
    )
    centres = np.column_stack([(cars[:, 0] + cars[:, 2]) / 2, (cars[:, 1] + cars[:, 3]) / 2])
    det = load_detector(model_dir, peaks=PeakParams(min_score=0.05))
    x, y, s = detect_image(det, img, SDD_M_PER_PX)
    xy = np.column_stack([x, y]) * SDD_M_PER_PX
    r = centre_ap(np.zeros(len(x), np.int64), xy, s, np.zeros(len(centres), np.int64),
                  centres * SDD_M_PER_PX)  # fmt: skip
    keep = s >= 0.3
    r3 = centre_ap(np.zeros(int(keep.sum()), np.int64), xy[keep], s[keep],
                   np.zeros(len(centres), np.int64), centres * SDD_M_PER_PX)  # fmt: skip
    return {
        "cars": len(centres), "ap": round(r.ap, 4), "precision_at_0.3": round(r3.precision, 4),
        "recall_at_0.3": round(r3.recall, 4), "detections_at_0.3": int(keep.sum()),
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short flights and training")
    ap.add_argument("--work", type=Path, default=None, help="keep flights in this folder")
    ap.add_argument(
        "--from-log", type=Path, default=None,
        help="write the results from the rows a finished run printed (its report step failed)",
    )  # fmt: skip
    ap.add_argument("--run-s", type=float, default=None, help="with --from-log: the run's time")
    ap.add_argument("--run-how", default="", help="with --from-log: the run's command and time")
    args = ap.parse_args()
    if args.from_log is not None:
        _report_from_log(args.from_log, args.run_s, args.quick, args.run_how)
        return
    quick = args.quick
    # Flights of 30 s (150 frames each at 5 frames/s) in both modes: on the shared
    # 2-core machine rendering and aligning longer ones would not fit the bench's time.
    minutes = 0.5
    # Training time per model: the time limit ends each run (its learning rate annealed
    # within it); epochs only cap it.
    budget_s = 60.0 if quick else 120.0
    epochs = 40
    resolutions = {c: r[:1] if quick else r for c, r in RESOLUTIONS.items()}
    work = args.work or Path(tempfile.mkdtemp(prefix="bench-detect-"))
    work.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    train_world = load_world(ROOT / "examples/worlds/city_small.json")
    test_world = World(WorldParams(seed=TEST_WORLD, size_m=(600.0, 600.0)))
    ortho_world = aukerman_world(work)
    plan: list[tuple[str, World, int, float, Route]] = [
        ("train1", train_world, 1, DEFAULT_START_T, CITY_ROUTE),
        *(
            (f"train{2 + i}", dense_world(ws), 2 + i, DEFAULT_START_T + 1800.0, CITY_ROUTE)
            for i, ws in enumerate(DENSE_TRAIN_WORLDS)
        ),
        ("test", test_world, 5, DEFAULT_START_T, CITY_ROUTE),
        ("test_later", test_world, 5, DEFAULT_START_T + 3600.0, CITY_ROUTE),
    ]
    train_ortho = toledo_world(work)
    if train_ortho is not None:
        plan.insert(3, ("train_ortho", train_ortho, 6, DEFAULT_START_T, TOL_ROUTE))
    if ortho_world is not None:
        plan.append(("test_ortho", ortho_world, 5, DEFAULT_START_T, AUK_ROUTE))
    flights = {}
    for name, world, seed, t0, route in plan:
        d = work / name
        if not (d / "flight.json").is_file():
            print(f"simulating {name} ...", flush=True)
            make_flight(d, world, seed, minutes, t0, route)
        flights[name] = d
    train_names = [k for k in flights if k.startswith("train")]
    print("aligning ...", flush=True)
    H = {k: aligned(v) for k, v in flights.items()}
    truth = {k: truth_table(flights[k]) for k in flights if k.startswith("test")}
    rows: list[dict[str, Any]] = []
    best_models: dict[str, Path] = {}
    timing_frames = hd_frames(flights["test"], H["test"], 12 if quick else 16)
    gp_why = general_run.available()
    if gp_why is not None:
        print(f"general-purpose detector skipped: {gp_why}", flush=True)
    for cls, res_list in resolutions.items():
        for res in res_list:
            # One torch thread: the machine is shared, and two threads that wait on each
            # other under load train 3 to 6 times slower than one.
            p = TrainParams(cls=cls, m_per_px=res, epochs=epochs, time_limit_s=budget_s,
                            max_frames=60 if quick else 150, patience=8,
                            threads=1)  # fmt: skip
            samples: list[Sample] = []
            for k in train_names:
                fd = read_flight_dir(flights[k])
                zones = zones_px(flights[k], toledo_zones_m()) if k == "train_ortho" else None
                samples += collect(
                    flight_frames(fd, H[k]), _ann(flights[k]), set(H[k]), p, k, zones
                )
            for kind in ("change-aware", "single-frame", "background"):
                out = work / "models" / f"{cls}_{res}_{kind}"
                t0 = time.perf_counter()
                if kind == "background":
                    background_model(out, cls, (p.size_m, p.size_m), res)  # type: ignore[arg-type]
                    train_s, val_ap = 0.0, float("nan")
                else:
                    sf = kind == "single-frame"
                    ss = [Sample(s.image[..., :3], s.centres_px, s.flight, s.frame_idx)
                          for s in samples] if sf else samples  # fmt: skip
                    pk = TrainParams(**{**p.__dict__, "single_frame": sf})
                    res_t = train(ss, pk, out)
                    train_s, val_ap = time.perf_counter() - t0, res_t.best_ap
                det = load_detector(out, threads=2, peaks=PeakParams(min_score=0.05))
                fd = read_flight_dir(flights["test"])
                t1 = time.perf_counter()
                cols = detect_flight(fd, _table(H["test"]), det)
                detect_s = time.perf_counter() - t1
                sc: dict[str, Any] = score(cols, truth["test"], flights["test"], cls)
                if cls == "car" and "test_ortho" in flights:
                    fo = read_flight_dir(flights["test_ortho"])
                    co = detect_flight(fo, _table(H["test_ortho"]), det)
                    so = score(co, truth["test_ortho"], flights["test_ortho"], cls, baked_mask)
                    sc |= {f"ortho_{k}": v for k, v in so.items()}
                row: dict[str, Any] = {
                    "cls": cls, "m_per_px": res, "kind": kind, **sc,
                    "val_ap": round(val_ap, 4), "train_s": round(train_s, 1),
                    "flight_detect_s": round(detect_s, 1),
                    "fps_1080p": round(fps_of(det, timing_frames), 2),
                    "ms_per_frame_1080p": None,
                }  # fmt: skip
                row["ms_per_frame_1080p"] = round(1000 / row["fps_1080p"], 1)
                # The held-out score: the lower of the two held-out worlds where both exist.
                row["ap_heldout"] = min(row["ap_all"], row.get("ortho_ap_all", row["ap_all"]))
                print(row, flush=True)
                rows.append(row)
                best = _pick(rows, cls, kind, "ap_heldout")["ap_heldout"]
                if kind == "change-aware" and row["ap_heldout"] >= best:
                    best_models[cls] = out
        if gp_why is None:
            rows.append(general_row(cls, flights, train_names, truth, H, work, 3 * budget_s, quick))
            print(rows[-1], flush=True)
    # I_k from the same flight vs from the flight an hour earlier, best change-aware models.
    longterm = []
    for cls in resolutions:
        det = load_detector(best_models[cls], threads=2, peaks=PeakParams(min_score=0.05))
        fd_later = read_flight_dir(flights["test_later"])
        for source in ("same flight", "earlier flight"):
            mem = None
            if source == "earlier flight":
                mem = LongTermMemory(15.0, 2000)
                st = FrameStacker(det.stack_params, mem)
                for f in flight_frames(read_flight_dir(flights["test"]), H["test"]):
                    st.push(*f)
            cols = detect_flight(fd_later, _table(H["test_later"]), det, memory=mem)
            sc = score(cols, truth["test_later"], flights["test_later"], cls)
            longterm.append({"cls": cls, "long_term_source": source, **sc})
            print(longterm[-1], flush=True)
    onnx = backend_fps(best_models["pedestrian"], timing_frames)
    print("backends:", onnx)
    sdd = sdd_check(best_models["car"])
    print("SDD:", sdd)
    gp_note = f"skipped: {gp_why}" if gp_why else GP_NOTE
    _report(rows, longterm, onnx, sdd, quick, time.perf_counter() - t_start, list(resolutions),
            gp_note)  # fmt: skip


def _report_from_log(log: Path, run_s: float | None, quick: bool, run_how: str) -> None:
    """Results from a run's printed rows: one dict per line (rows, then the long-term
    rows), then ``backends: {...}`` and ``SDD: {...}`` (see main)."""
    import ast

    def parse(text: str) -> Any:
        return ast.literal_eval(text.replace("nan", "None"))

    def nan(d: dict[str, Any]) -> dict[str, Any]:
        return {k: float("nan") if v is None else v for k, v in d.items()}

    rows, longterm, onnx, sdd, gp_note = [], [], {}, None, ""
    for line in log.read_text().splitlines():
        if line.startswith("{"):
            d = nan(parse(line))
            (longterm if "long_term_source" in d else rows).append(d)
        elif line.startswith("backends: "):
            onnx = parse(line.removeprefix("backends: "))
        elif line.startswith("SDD: "):
            sdd = parse(line.removeprefix("SDD: "))
        elif line.startswith("general-purpose detector skipped: "):
            gp_note = "skipped: " + line.removeprefix("general-purpose detector skipped: ")
    if not gp_note:
        gp_note = GP_NOTE
    classes = list(dict.fromkeys(r["cls"] for r in rows))
    source = f"{log}: the rows printed by {run_how}" if run_how else str(log)
    _report(rows, longterm, onnx, sdd, quick, run_s or float("nan"), classes, gp_note,
            rebuilt_from=source)  # fmt: skip


def _ann(flight: Path) -> Any:
    from skyquery.detect.data import from_groundtruth

    fd = read_flight_dir(flight)
    return from_groundtruth(flight, fd.flight.camera)


def _table(H_of: dict[int, np.ndarray]) -> Any:
    from skyquery.align.frames_table import FramesTable

    fi = np.array(sorted(H_of), dtype=np.int64)
    return FramesTable(
        frame_idx=fi, t=fi.astype(float), H_img_to_world=np.stack([H_of[int(f)] for f in fi])
    )


def _pick(rows: list[dict[str, Any]], cls: str, kind: str, key: str = "ap_all") -> dict[str, Any]:
    cand = [r for r in rows if r["cls"] == cls and r["kind"] == kind]
    return max(cand, key=lambda r: r[key])


def _report(rows: list[dict[str, Any]], longterm: list[dict[str, Any]], onnx: dict[str, float],
            sdd: dict[str, Any] | None, quick: bool, total_s: float,
            classes: list[str], gp_note: str, rebuilt_from: str | None = None,
            ) -> None:  # fmt: skip
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ca_p, sf_p = (
        _pick(rows, "pedestrian", "change-aware"),
        _pick(rows, "pedestrian", "single-frame"),
    )
    ca_c = _pick(rows, "car", "change-aware", "ap_heldout")
    ped_ca_rows = [r for r in rows if r["cls"] == "pedestrian" and r["kind"] == "change-aware"]
    # The ablation: the same network at the same processing resolution, with and without
    # the two older frames. Each resolution's gain; the headline is the best resolution's.
    same_res = {
        r["m_per_px"]: r["ap_all"]
        - _pick([q for q in rows if q["m_per_px"] == r["m_per_px"]], "pedestrian", "single-frame")[
            "ap_all"
        ]
        for r in ped_ca_rows
    }
    gain_res = max(same_res, key=lambda k: same_res[k])
    # The speed target holds at the resolution that holds the AP gain: the fastest
    # resolution whose gain reaches 0.10, else the one with the largest gain.
    ok = [r for r in ped_ca_rows if same_res[r["m_per_px"]] >= 0.10]
    at = (
        max(ok, key=lambda r: r["fps_1080p"])
        if ok
        else max(ped_ca_rows, key=lambda r: same_res[r["m_per_px"]])
    )
    lt_car = {r["long_term_source"]: r for r in longterm if r["cls"] == "car"}
    lt_stopped = lt_car.get("earlier flight", {}).get("ap_stopped", 0.0)
    train_min = max(r["train_s"] for r in ped_ca_rows) / 60
    gp = [r for r in rows if r["cls"] == "pedestrian" and r["kind"] == "general-purpose"]
    targets = [
        target(
            "pedestrian AP gain, change-aware over single-frame at the same processing "
            f"resolution (best: {gain_res} m/px)", same_res[gain_res], 0.10, "AP", ">=",
        ),
        target(
            "pedestrian AP gain, best change-aware over best single-frame (any resolutions: "
            f"{ca_p['m_per_px']} vs {sf_p['m_per_px']} m/px)",
            ca_p["ap_all"] - sf_p["ap_all"], 0.10, "AP", ">=",
        ),
        target(
            "car AP on the held-out flights (parked included; the lower of world "
            f"{TEST_WORLD} and the orthophoto world)", ca_c["ap_heldout"], 0.90, "AP", ">=",
        ),
        target(
            f"frames/s at 1920x1080 (pedestrians, 2 threads, {at['m_per_px']} m/px)",
            at["fps_1080p"], 15.0, "1/s", ">=",
        ),
        target("pedestrian model training time", train_min, 20.0, "min", "<="),
        target("stopped-car AP, I_k from an hour earlier", lt_stopped, 0.90, "AP", ">="),
    ]  # fmt: skip
    if gp:
        g = gp[0]
        targets += [
            target(
                "pedestrian AP, best change-aware minus the general-purpose detector "
                f"({g['arch']}, {g['train_s']:.0f} s of training)",
                ca_p["ap_all"] - g["ap_all"], 0.0, "AP", ">",
            ),
            target(
                "inference speed, change-aware (at the gain's resolution) over the "
                "general-purpose detector, 1080p", at["fps_1080p"] / g["fps_1080p"], 5.0, "x",
                ">=",
            ),
        ]  # fmt: skip
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    marks = {
        "change-aware": "o-", "single-frame": "s--", "background": "^:", "general-purpose": "D",
    }  # fmt: skip
    for ax, cls in zip(axes, classes, strict=True):
        for kind, m in marks.items():
            rr = sorted(
                (r for r in rows if r["cls"] == cls and r["kind"] == kind),
                key=lambda r: r["ms_per_frame_1080p"],
            )
            line = ax.plot(
                [r["ms_per_frame_1080p"] for r in rr], [r["ap_all"] for r in rr], m, label=kind
            )
            if any("ortho_ap_all" in r for r in rr):
                ax.plot(
                    [r["ms_per_frame_1080p"] for r in rr], [r["ortho_ap_all"] for r in rr],
                    m[0] + ":", mfc="none", color=line[0].get_color(),
                    label=f"{kind}, orthophoto world",
                )  # fmt: skip
            for r in rr:
                ax.annotate(
                    f"{r['m_per_px']} m/px", (r["ms_per_frame_1080p"], r["ap_all"]), fontsize=7
                )
        ax.set_xscale("log")
        ax.set_xlabel("time per 1920x1080 frame, ms (2 threads, log scale)")
        ax.set_ylabel("AP (hit within 1 m)")
        ax.set_title(f"{cls}s, held-out world {TEST_WORLD}")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(
        "Change-aware detection: AP against time per frame" + (" (quick)" if quick else "")
    )
    fig.tight_layout()
    fig.savefig(results_path("detect", ".png"), dpi=120)
    out = write_results(
        "detect", quick=quick, targets=targets, rows=rows, long_term=longterm,
        fps_1080p_by_backend=onnx, sdd_real_image=sdd, general_purpose=gp_note,
        **({"rebuilt_from_log": rebuilt_from} if rebuilt_from else {}),
        tuned_on=f"world seed {TRAIN_WORLD} (flights 1, 2)",
        reported_on=f"world seed {TEST_WORLD} (flight seed 5)", total_s=round(total_s, 1),
    )  # fmt: skip
    print(f"wrote {out}")
    for t in targets:
        met = "met" if t["met"] else "NOT met"
        print(f"  {t['name']}: {t['value']:.3f} (goal {t['compare']} {t['goal']}) {met}")


if __name__ == "__main__":
    main()
