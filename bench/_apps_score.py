"""The apps bench's scoring: the three programs' outputs against the simulator's truth.

The matching rules (all one-to-one, maximum matchings) are those of ``bench/apps.py``'s
docstring; :func:`score_apps` applies them to one run's dataframes, whatever made them
(the ground-truth detection source or the whole chain of video, alignment and trained
detectors). The helpers are importable (``tests/bench/test_apps_score.py`` tests them on
hand-made cases).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

from skyquery.engine.dataframes import Detections, Frame, Matrix, Sequences
from skyquery.flight.groundtruth import ParkedIntervals, WorldTruth
from skyquery.geo.grid import Grid
from skyquery.sim.world import World

FloatArray = npt.NDArray[np.float64]

#: A parked car counts as a spot's evidence when seen over at least this span (the
#: program's ``duration > 120``).
SPOT_SEEN_S = 120.0
#: ped_road: frames on the carriageway a sighting needs (the program's ``length > 3``).
PED_MIN_FRAMES = 4
#: hazards: a sighting counts when it lasts more than this (the program's ``duration > 5``).
HAZARD_MIN_S = 5.0
#: The applications, by the dataframe each is scored on.
APPS = ("spots", "ped_road", "hazards")
#: "The same F1": OrthoimageSIFT's mean F1 within this of the fast method's best.
SAME_F1 = 0.02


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
    # An empty frame's pool may have no ``object_id`` column, and a trained detector's
    # detections never have one: then no sequence has a true object.
    if len(seqs) == 0 or "object_id" not in seqs.detections.extra:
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


def prf(d: dict[str, float]) -> str:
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


@dataclass(frozen=True)
class AppScores:
    """One run's scores: each program's, per sighting and per event, and the counts' MAE."""

    spots: dict[str, Any]
    ped_road: dict[str, float]
    ped_road_per_event: dict[str, float]
    hazards: dict[str, float]
    hazards_per_event: dict[str, float]
    counts_mae: float
    counts_cells: int
    raw_mae: float
    raw_mae_occupied: float
    jaywalks: int
    cycle_stops: int

    def summary(self) -> dict[str, Any]:
        """The scores as JSON-ready values (the spots' plotting arrays left out)."""
        drop = {"cx", "cy", "matched", "polys"}
        return {
            "spots": {k: v for k, v in self.spots.items() if k not in drop},
            "ped_road": self.ped_road, "ped_road_per_event": self.ped_road_per_event,
            "hazards": self.hazards, "hazards_per_event": self.hazards_per_event,
            "counts_mae": self.counts_mae, "counts_cells": self.counts_cells,
            "raw_mae": self.raw_mae, "raw_mae_occupied": self.raw_mae_occupied,
            "jaywalks": self.jaywalks, "cycle_stops": self.cycle_stops,
        }  # fmt: skip


def score_apps(
    frames: dict[str, Frame], world: World, wtruth: WorldTruth, truth: Detections, now_t: float
) -> AppScores:
    """Score one run's dataframes against the simulator's truth.

    Parameters
    ----------
    frames
        The project's dataframes by name (``spots``, ``ped_road``, ``hazards``, ``raw``,
        ``counts``).
    world, wtruth
        The simulated world and its ``world/`` truth tables.
    truth
        The true objects in view in the scored flights (``objects.csv``, with
        ``extra['object_id']``): what could have been seen.
    now_t
        The time of the last scored frame (``counts`` is scored there).
    """
    sp, pk, jw, cs = wtruth.spots, wtruth.parked, wtruth.jaywalks, wtruth.cycle_stops
    wkt = dict(zip(sp.spot_id.astype(int).tolist(), sp.wkt.tolist(), strict=True))
    span = seen_spans(truth, pk.object_id.astype(np.int64), pk.t_start, pk.t_end)
    spot_ids = np.unique(pk.spot_id[span >= SPOT_SEEN_S].astype(np.int64))
    spots = frames["spots"]
    assert isinstance(spots, Matrix)
    sc = score_spots(spots, wkt, spot_ids)

    # ped_road: a sighting counts when the walker was in view on the traffic lanes (not the
    # cycle or parking lanes, nor the kerb margin) in at least 4 frames.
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
    sj, sj_ev = score_both(ped_road, j_runs, j_runs.n_on >= PED_MIN_FRAMES, j_oid, lines,
                           jw.t_start, jw.t_end)  # fmt: skip
    c_oid = cs.object_id.astype(np.int64)
    c_runs = sighting_runs(truth, c_oid, cs.t_start, cs.t_end)
    hazards = frames["hazards"]
    assert isinstance(hazards, Sequences)
    sh, sh_ev = score_both(hazards, c_runs, c_runs.t1 - c_runs.t0 > HAZARD_MIN_S, c_oid,
                           list(shapely.points(cs.x_m, cs.y_m)), cs.t_start,
                           cs.t_end)  # fmt: skip

    # Counts: the forecast ``counts`` at the last frame time, and each ``raw`` observation.
    centre = np.zeros((int(sp.spot_id.max()) + 1, 2))
    cen = shapely.centroid(shapely.from_wkt(np.asarray(sp.wkt, dtype=object)))
    centre[sp.spot_id.astype(int)] = shapely.get_coordinates(cen)
    raw, counts = frames["raw"], frames["counts"]
    assert isinstance(raw, Matrix) and isinstance(counts, Matrix)
    cm = np.isin(counts.cell_id, np.unique(raw.cell_id))
    truth_now = true_counts(counts.grid, counts.cell_id[cm], np.full(int(cm.sum()), now_t), pk,
                            centre)  # fmt: skip
    mae_counts = float(np.mean(np.abs(counts.value[cm] - truth_now))) if cm.any() else 0.0
    truth_raw = true_counts(raw.grid, raw.cell_id, raw.t, pk, centre)
    err = np.abs(raw.value - truth_raw)
    occupied = truth_raw > 0
    return AppScores(
        spots=sc, ped_road=sj, ped_road_per_event=sj_ev, hazards=sh, hazards_per_event=sh_ev,
        counts_mae=mae_counts, counts_cells=int(cm.sum()),
        raw_mae=float(np.mean(err)) if len(raw) else 0.0,
        raw_mae_occupied=float(np.mean(err[occupied])) if occupied.any() else 0.0,
        jaywalks=len(jw.object_id), cycle_stops=len(cs.object_id),
    )  # fmt: skip


def speed_ratio(chain: dict[str, Any]) -> dict[str, Any]:
    """OrthoimageSIFT's alignment time at the fast method's best mean F1, over the fast's.

    ``chain`` maps each configuration to ``{"method", "first": {"f1": {app: F1},
    "align_s_per_frame"}}``. The fast method's best is its highest mean F1 over
    :data:`APPS` (the cheaper on a tie); OrthoimageSIFT's point is its cheapest with a mean
    F1 within :data:`SAME_F1` of that (``reached``), else its most accurate.
    """

    def pts(method: str) -> list[tuple[float, float, str]]:
        return [(float(np.mean([e["first"]["f1"][a] for a in APPS])),
                 e["first"]["align_s_per_frame"], k)
                for k, e in chain.items() if e["method"] == method]  # fmt: skip

    fast, ortho = pts("fast"), pts("ortho-sift")
    if not fast or not ortho:
        return {"ratio": 0.0, "reached": False, "note": "fast or ortho-sift did not run"}
    best = max(fast, key=lambda p: (p[0], -p[1]))
    near = [p for p in ortho if p[0] >= best[0] - SAME_F1]
    reached = bool(near)
    ref = min(near, key=lambda p: p[1]) if near else max(ortho, key=lambda p: (p[0], -p[1]))
    return {
        "ratio": ref[1] / best[1] if best[1] > 0 else 0.0, "reached": reached,
        "fast": {"config": best[2], "mean_f1": best[0], "align_s_per_frame": best[1]},
        "ortho_sift": {"config": ref[2], "mean_f1": ref[0], "align_s_per_frame": ref[1]},
        "note": "ortho-sift's cheapest scale within 0.02 of the fast method's best mean F1"
        if reached else "ortho-sift never came within 0.02 of the fast method's best mean "
        "F1: the ratio is against its most accurate scale (it would need more time)",
    }  # fmt: skip
