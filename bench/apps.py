"""Claim: the paper's three applications find what the simulated world holds.

The parking, pedestrian and hazard programs (``examples/programs/*.sky``, run as one
project, unchanged but for the parking grid) run over a simulated fleet in fast mode: drones
survey a procedural city lawn-mower style, sortie after sortie, for hours, and the
``'groundtruth'`` detection source turns the simulator's true objects into noisy detections
(position jitter, misses, false positives). ``car_model`` and ``ped_model`` are served by
that source, keeping cars and pedestrians respectively.

The Import layers ``crosswalks.png`` and ``cycling-lanes.png`` are drawn from the world's
plan (0.25 m pixels, a ``.pgw`` world file in region metres) in the working folder beside
copies of the programs.

Scores (the matching rules; all one-to-one, maximum matchings):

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
  event's object (majority object id) or pass within 3 m of the event during the run.
  The per-event score (one truth row per event with a counted sighting; any sequence may
  match its event) is reported beside it; for hazards it is also a target, with the same
  goal, named "reported": the bench's pass/fail stays on the per-sighting score, the paper's
  unit.
* **ped_road** sightings count when the walker was in view on the carriageway (kerb to
  kerb, not the 0.5 m stepped beyond each kerb) in at least 4 frames, the program's
  ``length > 3``.
* **hazards** sightings count when they last more than 5 s (the program's
  ``duration > 5``).
* **counts MAE**: for each row of ``counts`` (cell, observation time), the true number of
  cars parked (by ``parked_intervals.csv``) with their spot's centre in the cell at that
  time; mean absolute error over rows.

Usage: ``python bench/apps.py [--quick]``. ``--quick`` flies 1 hour with one drone, the full run 3
hours with two drones. Writes bench/results/apps.json and apps.png (the spots map).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import shapely
from PIL import Image
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import results_path, target, write_results
from skyquery.engine import parse_project
from skyquery.engine.context import DetectionSource, MemoryContext
from skyquery.engine.dataframes import Detections, Matrix, Sequences
from skyquery.engine.execute import Executor
from skyquery.engine.ops.detection import GroundTruthParams, GroundTruthSource
from skyquery.engine.plan import PlanParams, plan_project
from skyquery.flight.groundtruth import WORLD_DIR, ParkedIntervals, read_world_truth
from skyquery.geo.grid import Grid
from skyquery.geo.raster import rasterize_mask
from skyquery.sim.agents import AgentsParams
from skyquery.sim.drone import DroneParams, Route
from skyquery.sim.fleet import FleetParams, run_fleet
from skyquery.sim.world import World, WorldParams

ROOT = Path(__file__).resolve().parents[1]
PROGRAMS = ("parking.sky", "pedestrians.sky", "hazards.sky")
MODELS = {"car_model": "car", "ped_model": "pedestrian"}
FloatArray = npt.NDArray[np.float64]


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


def f1(tp: int, n_pred: int, n_true: int) -> tuple[float, float, float]:
    """Precision, recall and F1 (0 when undefined)."""
    p = tp / n_pred if n_pred else 0.0
    r = tp / n_true if n_true else 0.0
    return p, r, (2 * p * r / (p + r) if p + r else 0.0)


def max_matching(rows: np.ndarray, cols: np.ndarray, n_rows: int, n_cols: int) -> np.ndarray:
    """Maximum one-to-one matching of an allowed-pairs graph: the column of each row or -1."""
    if n_rows == 0 or n_cols == 0 or len(rows) == 0:
        return np.full(n_rows, -1)
    g = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_rows, n_cols))
    return np.asarray(maximum_bipartite_matching(g, perm_type="column"))


def majority_object(seqs: Sequences) -> np.ndarray:
    """Each sequence's most frequent true object id among its detections (-1: none)."""
    out = np.full(len(seqs), -1, dtype=np.int64)
    if len(seqs) == 0:  # an empty frame's pool may have no ``object_id`` column
        return out
    oid = seqs.detections.extra["object_id"][seqs.members]
    s = seqs.sequence_of_member
    order = np.lexsort((oid, s))
    so, ss = oid[order], s[order]
    key_new = np.ones(len(so), bool)
    key_new[1:] = (so[1:] != so[:-1]) | (ss[1:] != ss[:-1])
    starts = np.flatnonzero(key_new)
    counts = np.diff(np.append(starts, len(so)))
    best = np.zeros(len(seqs), dtype=np.int64)
    for st, c in zip(starts, counts, strict=True):  # one entry per (sequence, object) pair
        q = ss[st]
        if c > best[q] and so[st] >= 0:
            best[q], out[q] = c, so[st]
    return out


# ------------------------------------------------------------------ simulation


@dataclass(frozen=True)
class Setup:
    """One bench configuration."""

    world_seed: int = 7
    size_m: float = 500.0
    hours: float = 1.5
    n_drones: int = 1
    fps: float = 10.0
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


def simulate(s: Setup, work: Path) -> tuple[World, list[Path]]:
    """Fly the fleet (fast mode) and return the world and the flight directories."""
    world = World(WorldParams(seed=s.world_seed, size_m=(s.size_m, s.size_m)))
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
    return world, [f.out_dir for f in res.flights]


def write_programs(world: World, s: Setup, work: Path) -> list[tuple[str, str]]:
    """The programs and their Import layers in ``work``; the parking grid at ``parking_cell_m``."""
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
    return out


def run_apps(
    s: Setup, work: Path, world: World, dirs: list[Path]
) -> tuple[dict[str, object], GroundTruthSource, float]:
    """Run the project flight by flight (one batch per flight); frames by name, source, s."""
    progs = write_programs(world, s, work)
    plan = plan_project(parse_project(progs), PlanParams(default_cell_m=s.cell_m), check_files=True)
    gts = GroundTruthSource.from_flight_dirs(
        dirs,
        GroundTruthParams(
            jitter_m=s.jitter_m,
            miss_rate=s.miss_rate,
            false_positives_per_frame=s.false_positives_per_frame,
            seed=s.noise_seed,
        ),
    )
    src: DetectionSource = ClassModels(gts, MODELS)
    ctx = MemoryContext.from_tables(
        src, gts.footprints, bounds_m=world.bounds_m, region=world.region, base_dir=work
    )
    ex = Executor(plan, ctx, persist=False)
    order = np.argsort(gts.footprints.t, kind="stable")
    flights = list(dict.fromkeys(gts.footprints.flight_id[order].tolist()))
    t0 = time.perf_counter()
    for f in flights:
        ex.run_batch([f])
    run_s = time.perf_counter() - t0
    frames = {name: ex.frame(name) for name in plan.names}
    return frames, gts, run_s


# ------------------------------------------------------------------ scoring


def seen_spans(truth: Detections, oid: np.ndarray, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
    """For each interval (object, t0, t1): last minus first sighting inside it (0: never)."""
    tid = truth.extra["object_id"]
    order = np.lexsort((truth.t, tid))
    sid, st = tid[order], truth.t[order]
    out = np.zeros(len(oid))
    lo = np.searchsorted(sid, oid, side="left")
    hi = np.searchsorted(sid, oid, side="right")
    for k in range(len(oid)):  # one step per event (hundreds), not per detection
        t = st[lo[k] : hi[k]]
        t = t[(t >= t0[k]) & (t <= t1[k])]
        if len(t):
            out[k] = t[-1] - t[0]
    return out


def score_spots(spots: Matrix, spots_wkt: dict[int, str], true_ids: np.ndarray) -> dict[str, float]:
    """One-to-one F1 of thinned cells against spots (a pair within one cell side)."""
    on = spots.value > 0
    g = spots.grid
    c = g.cell_m
    x0, y0 = g.origin_m
    cx, cy = x0 + (spots.j[on] + 0.5) * c, y0 + (spots.i[on] + 0.5) * c
    cells = shapely.box(cx - c / 2, cy - c / 2, cx + c / 2, cy + c / 2)
    polys = shapely.from_wkt(np.asarray([spots_wkt[int(k)] for k in true_ids], dtype=object))
    tree = shapely.STRtree(polys)
    if len(cells) and len(polys):
        ci, pi = tree.query(cells, predicate="dwithin", distance=c)
    else:
        ci = pi = np.zeros(0, np.int64)
    match = max_matching(ci, pi, len(cells), len(polys))
    tp = int((match >= 0).sum())
    p, r, f = f1(tp, len(cells), len(polys))
    # The lenient (many-to-one) reading, as the paper's figure colours it.
    hit_cell = np.zeros(len(cells), bool)
    hit_cell[ci] = True
    hit_spot = np.zeros(len(polys), bool)
    hit_spot[pi] = True
    pl, rl = hit_cell.mean() if len(cells) else 0.0, hit_spot.mean() if len(polys) else 0.0
    return {
        "cells": len(cells), "spots": len(polys), "tp": tp, "precision": p, "recall": r,
        "f1": f, "lenient_precision": float(pl), "lenient_recall": float(rl),
        "lenient_f1": float(2 * pl * rl / (pl + rl)) if pl + rl else 0.0,
        "cx": cx, "cy": cy, "matched": match >= 0, "polys": polys,
    }  # fmt: skip


@dataclass(frozen=True)
class Sightings:
    """The runs in which the drones saw the events: one row per (event, flight, run).

    A run is a maximal stretch of one flight's frames in which the event's object is in
    view (in ``objects.csv``) during the event, a gap of at most ``gap_s`` bridged.
    """

    event: np.ndarray  # index into the event table
    flight: np.ndarray  # flight id
    t0: FloatArray  # first sighting of the run
    t1: FloatArray  # last sighting
    n: np.ndarray  # sightings in the run
    n_on: np.ndarray  # of those, sightings where the ``on`` test held

    def __len__(self) -> int:
        return len(self.event)


def sighting_runs(
    truth: Detections,
    ev_oid: np.ndarray,
    t0: FloatArray,
    t1: FloatArray,
    gap_s: float = 1.0,
    on: Callable[[np.ndarray, FloatArray, FloatArray], np.ndarray] | None = None,
) -> Sightings:
    """The sighting runs of events ``(object id, t0, t1)`` (object ids unique per event).

    ``on(event, x_m, y_m)`` marks the sightings that count towards ``n_on``.
    """
    tid = truth.extra["object_id"]
    order = np.argsort(ev_oid, kind="stable")
    pos = np.clip(np.searchsorted(ev_oid[order], tid), 0, max(len(ev_oid) - 1, 0))
    ev = order[pos] if len(ev_oid) else np.zeros(len(tid), np.int64)
    ok = len(ev_oid) > 0
    keep = (ev_oid[ev] == tid) & (truth.t >= t0[ev]) & (truth.t <= t1[ev]) if ok else (
        np.zeros(len(tid), bool))  # fmt: skip
    ev, t = ev[keep], truth.t[keep]
    _, fcode = np.unique(truth.flight_id[keep].astype(str), return_inverse=True)
    hit = on(ev, truth.x_m[keep], truth.y_m[keep]) if on is not None else np.ones(len(ev), bool)
    o = np.lexsort((t, fcode, ev))
    ev, fcode, t, hit, fl = ev[o], fcode[o], t[o], hit[o], truth.flight_id[keep][o]
    if len(ev) == 0:
        e = np.zeros(0, np.int64)
        return Sightings(e, np.zeros(0, object), np.zeros(0), np.zeros(0), e, e)
    new = np.ones(len(ev), bool)
    new[1:] = (ev[1:] != ev[:-1]) | (fcode[1:] != fcode[:-1]) | (np.diff(t) > gap_s)
    st = np.flatnonzero(new)
    en = np.append(st[1:], len(ev)) - 1
    n = np.diff(np.append(st, len(ev)))
    n_on = np.add.reduceat(hit.astype(np.int64), st)
    return Sightings(ev[st], fl[st], t[st], t[en], n, n_on)


def score_events(
    seqs: Sequences,
    ev_oid: np.ndarray,
    near: list[shapely.Geometry],
    t0: np.ndarray,
    t1: np.ndarray,
    radius_m: float = 3.0,
    flight: np.ndarray | None = None,
) -> dict[str, float]:
    """One-to-one F1 of sequences against events: same object, or near in space and time.

    With ``flight`` (one per event), the "events" are sightings: a sequence must also come
    from that flight and overlap ``[t0, t1]`` in time.
    """
    maj = majority_object(seqs)
    d = seqs.detections
    mem = seqs.members
    srow = seqs.sequence_of_member
    pts = shapely.points(d.x_m[mem], d.y_m[mem])
    first = mem[seqs.offsets[:-1]] if len(seqs) else np.zeros(0, np.int64)
    s_flight = d.flight_id[first]
    s_t0, s_t1 = seqs.start_t, seqs.end_t
    rows, cols = [], []
    for k in range(len(ev_oid)):  # one step per event
        same_obj = maj == ev_oid[k]
        inside = (d.t[mem] >= t0[k]) & (d.t[mem] <= t1[k])
        if flight is not None:
            same_obj &= (s_flight == flight[k]) & (s_t0 <= t1[k]) & (s_t1 >= t0[k])
            inside &= d.flight_id[mem] == flight[k]
        close = inside & shapely.dwithin(pts, near[k], radius_m)
        cand = np.union1d(np.flatnonzero(same_obj), srow[close])
        rows.extend(cand.tolist())
        cols.extend([k] * len(cand))
    match = max_matching(np.asarray(rows, np.int64), np.asarray(cols, np.int64), len(seqs),
                         len(ev_oid))  # fmt: skip
    tp = int((match >= 0).sum())
    p, r, f = f1(tp, len(seqs), len(ev_oid))
    # Lenient: a sequence is right when it matches any event (fragments of one count).
    ok = np.zeros(len(seqs), bool)
    ok[np.asarray(rows, np.int64)] = True
    hit = np.zeros(len(ev_oid), bool)
    hit[np.asarray(cols, np.int64)] = True
    pl = float(ok.mean()) if len(seqs) else 0.0
    rl = float(hit.mean()) if len(ev_oid) else 0.0
    return {"predicted": len(seqs), "events": len(ev_oid), "tp": tp, "precision": p,
            "recall": r, "f1": f, "lenient_precision": pl, "lenient_recall": rl,
            "lenient_f1": 2 * pl * rl / (pl + rl) if pl + rl else 0.0}  # fmt: skip


def score_both(
    seqs: Sequences,
    runs: Sightings,
    counted: np.ndarray,
    ev_oid: np.ndarray,
    near: list[shapely.Geometry],
    t0: FloatArray,
    t1: FloatArray,
) -> tuple[dict[str, float], dict[str, float]]:
    """The per-sighting score (the target) and the per-event score of ``seqs``.

    Per sighting, the truth is each counted run; per event, each event with a counted run.
    """
    r = np.flatnonzero(counted)
    e = runs.event[r]
    per_sighting = score_events(
        seqs, ev_oid[e], [near[k] for k in e], runs.t0[r], runs.t1[r], flight=runs.flight[r]
    )
    ev = np.unique(e)
    per_event = score_events(seqs, ev_oid[ev], [near[k] for k in ev], t0[ev], t1[ev])
    return per_sighting, per_event


def _prf(d: dict[str, float]) -> str:
    """``P / R / F1`` of a score, to 3 places."""
    return f"{d['precision']:.3f} / {d['recall']:.3f} / {d['f1']:.3f}"


def true_counts(
    grid: Grid, cell: np.ndarray, t: np.ndarray, pk: ParkedIntervals, centre: np.ndarray
) -> np.ndarray:
    """Cars parked (by the intervals) with their spot's centre in ``cell`` at time ``t``."""
    sc = grid.cell_id(centre[:, 0], centre[:, 1])[pk.spot_id.astype(np.int64)]
    out = np.zeros(len(cell))
    for c in np.intersect1d(np.unique(sc), cell):  # one step per occupied cell
        q = np.flatnonzero(cell == c)
        k = sc == c
        a, b = pk.t_start[k], pk.t_end[k]
        out[q] = ((t[q, None] >= a[None]) & (t[q, None] < b[None])).sum(axis=1)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one drone for one hour")
    ap.add_argument("--work", type=Path, default=None, help="working folder (default: a temp)")
    args = ap.parse_args()
    s = Setup(hours=1.0, n_drones=1) if args.quick else Setup(hours=3.0, n_drones=2)
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        world, dirs = simulate(s, work)
        sim_s = time.perf_counter() - t0
        frames, gts, run_s = run_apps(s, work, world, dirs)
        wt = work / "fleet" / WORLD_DIR
        wtruth = read_world_truth(wt)
    sp, pk, jw, cs = wtruth.spots, wtruth.parked, wtruth.jaywalks, wtruth.cycle_stops
    truth = gts.truth
    wkt = dict(zip(sp.spot_id.astype(int).tolist(), sp.wkt.tolist(), strict=True))
    span = seen_spans(truth, pk.object_id.astype(np.int64), pk.t_start, pk.t_end)
    spot_ids = np.unique(pk.spot_id[span >= 120.0].astype(np.int64))
    spots = frames["spots"]
    assert isinstance(spots, Matrix)
    sc = score_spots(spots, wkt, spot_ids)

    # ped_road: a sighting counts when the walker was in view on the traffic lanes (not the
    # cycle or parking lanes, nor the kerb margin) in at least 4 frames, the program's
    # ``length > 3``.
    roads = world.plan.roads
    j_oid = jw.object_id.astype(np.int64)
    rid = jw.road_id.astype(np.int64)
    r_ns = np.asarray([roads[k].axis == "ns" for k in rid], bool)
    r_c = np.asarray([roads[k].center_m for k in rid])
    r_half = np.asarray([roads[k].half_carriageway_m for k in rid])

    def on_lanes(ev: np.ndarray, x: FloatArray, y: FloatArray) -> np.ndarray:
        return np.abs(np.where(r_ns[ev], x, y) - r_c[ev]) < r_half[ev]

    j_runs = sighting_runs(truth, j_oid, jw.t_start, jw.t_end, on=on_lanes)
    lines = [shapely.LineString([(a, b), (c, d)]) for a, b, c, d in
             zip(jw.x0_m, jw.y0_m, jw.x1_m, jw.y1_m, strict=True)]  # fmt: skip
    ped_road = frames["ped_road"]
    assert isinstance(ped_road, Sequences)
    sj, sj_ev = score_both(ped_road, j_runs, j_runs.n_on >= 4, j_oid, lines, jw.t_start,
                           jw.t_end)  # fmt: skip
    # hazards: a sighting counts when it lasted more than 5 s (the program's duration > 5).
    c_oid = cs.object_id.astype(np.int64)
    c_runs = sighting_runs(truth, c_oid, cs.t_start, cs.t_end)
    hazards = frames["hazards"]
    assert isinstance(hazards, Sequences)
    sh, sh_ev = score_both(hazards, c_runs, c_runs.t1 - c_runs.t0 > 5.0, c_oid,
                           list(shapely.points(cs.x_m, cs.y_m)), cs.t_start,
                           cs.t_end)  # fmt: skip

    # Counts: the forecast ``counts`` at the last frame time, and each ``raw`` observation.
    centre = np.zeros((int(sp.spot_id.max()) + 1, 2))
    cen = shapely.centroid(shapely.from_wkt(np.asarray(sp.wkt, dtype=object)))
    centre[sp.spot_id.astype(int)] = shapely.get_coordinates(cen)
    raw, counts = frames["raw"], frames["counts"]
    assert isinstance(raw, Matrix) and isinstance(counts, Matrix)
    now_t = float(np.nanmax(gts.footprints.t))
    seen_cells = np.unique(raw.cell_id)
    cm = np.isin(counts.cell_id, seen_cells)
    truth_now = true_counts(counts.grid, counts.cell_id[cm], np.full(int(cm.sum()), now_t), pk,
                            centre)  # fmt: skip
    mae_counts = float(np.mean(np.abs(counts.value[cm] - truth_now))) if cm.any() else 0.0
    truth_raw = true_counts(raw.grid, raw.cell_id, raw.t, pk, centre)
    mae_raw = float(np.mean(np.abs(raw.value - truth_raw))) if len(raw) else 0.0
    occupied = truth_raw > 0
    mae_raw_occ = float(np.mean(np.abs(raw.value - truth_raw)[occupied])) if occupied.any() else 0.0

    targets = [
        target("spots F1 (one-to-one)", sc["f1"], 0.9, "", ">="),
        target("ped_road F1 (per sighting)", sj["f1"], 0.8, "", ">="),
        target("hazards F1 (per sighting)", sh["f1"], 0.9, "", ">="),
        # Reported beside the per-sighting target; the pass/fail is on per sighting.
        target("hazards F1 (per event, reported)", sh_ev["f1"], 0.9, "", ">="),
    ]
    rows = [
        ("simulated hours x drones", f"{s.hours:g} x {s.n_drones}"),
        ("flights, frames", f"{len(dirs)}, {len(gts.footprints)}"),
        ("detections (cars, pedestrians)", f"{len(frames['cars'])}, {len(frames['ped'])}"),
        ("simulate (s), engine (s)", f"{sim_s:.1f}, {run_s:.1f}"),
        ("spots: cells / seen spots / matched", f"{sc['cells']} / {sc['spots']} / {sc['tp']}"),
        ("spots P / R / F1", f"{sc['precision']:.3f} / {sc['recall']:.3f} / {sc['f1']:.3f}"),
        ("spots lenient P / R / F1",
         f"{sc['lenient_precision']:.3f} / {sc['lenient_recall']:.3f} / {sc['lenient_f1']:.3f}"),
        ("ped_road: seqs / sightings / matched",
         f"{sj['predicted']} / {sj['events']} (of {len(jw.object_id)} jaywalks) / {sj['tp']}"),
        ("ped_road P / R / F1 (per sighting)",
         f"{sj['precision']:.3f} / {sj['recall']:.3f} / {sj['f1']:.3f}"),
        ("ped_road per event: events / P / R / F1",
         f"{sj_ev['events']} / {_prf(sj_ev)}"),
        ("hazards: seqs / sightings / matched",
         f"{sh['predicted']} / {sh['events']} (of {len(cs.object_id)} stops) / {sh['tp']}"),
        ("hazards P / R / F1 (per sighting)",
         f"{sh['precision']:.3f} / {sh['recall']:.3f} / {sh['f1']:.3f}"),
        ("hazards per event: events / P / R / F1",
         f"{sh_ev['events']} / {_prf(sh_ev)}"),
        ("per-event lenient F1 ped_road / hazards",
         f"{sj_ev['lenient_f1']:.3f} / {sh_ev['lenient_f1']:.3f}"),
        ("counts MAE at the end (seen cells)", f"{mae_counts:.3f} over {int(cm.sum())} cells"),
        ("raw MAE per observation (all / occupied)", f"{mae_raw:.3f} / {mae_raw_occ:.3f}"),
    ]  # fmt: skip
    w = max(len(a) for a, _ in rows)
    for a, b in rows:
        print(f"{a:<{w}}  {b}")
    for t in targets:
        print(f"target {t['name']}: {t['value']:.3f} {t['compare']} {t['goal']:g}"
              f" -> {'met' if t['met'] else 'NOT met'}")  # fmt: skip

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 8))
    for poly in sc["polys"]:
        xs, ys = poly.exterior.xy
        ax.fill(xs, ys, color="0.8", lw=0)
    m = sc["matched"]
    ax.scatter(sc["cx"][m], sc["cy"][m], s=3, c="tab:blue", label="spots cell, matched")
    ax.scatter(sc["cx"][~m], sc["cy"][~m], s=3, c="tab:red", label="spots cell, unmatched")
    ax.set_aspect("equal")
    ax.set_title(f"spots: F1 {sc['f1']:.2f} (grey: spots seen parked >= 120 s)")
    ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(results_path("apps", ".png"), dpi=100)
    drop = {"cx", "cy", "matched", "polys"}
    out = write_results(
        "apps", quick=args.quick, targets=targets, setup=s.__dict__,
        spots={k: v for k, v in sc.items() if k not in drop}, ped_road=sj, hazards=sh,
        ped_road_per_event=sj_ev, hazards_per_event=sh_ev,
        counts_mae=mae_counts, raw_mae=mae_raw, raw_mae_occupied=mae_raw_occ,
        simulate_s=sim_s, engine_s=run_s, flights=len(dirs),
    )  # fmt: skip
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
