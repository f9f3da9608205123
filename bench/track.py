"""Claim: our vectorised SORT is at least 3x faster than the per-track reference, same output.

The baseline here is NOT the published code (abewley/sort). It is a straightforward
re-implementation of it, written in this file: one Python object per track holding a
filterpy-style ``KalmanFilter`` (``np.dot`` per track, Joseph-form update), the published
association (``iou_batch`` then ``linear_sum_assignment``) and the published bookkeeping,
line for line. It stands in for the reference, which "does about 1,900 frames/s" on the
issue's machine timing only its tracking loop; that figure is quoted, not measured here.

Both trackers run over the 11 MOT15 training sequences in
``../shared/data/tracking/mot15/det/*/det.txt`` (5,500 frames), timing only the tracking
loop, as the published script does. Their outputs, written in SORT's track format, are
compared byte for byte, per sequence and repetition; the count of sequences identical in
every repetition is a target. The results are written either way, and the script exits
non-zero (after writing) when a sequence differs. ``--quick`` times fewer repetitions.

Usage: ``python bench/track.py [--quick]``. Writes bench/results/track.json and track.png.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "tracking" / "mot15"
#: The published reference's speed on the issue's machine (tracking loop only), frames/s.
REFERENCE_FPS_QUOTED = 1900.0


# --- the per-track baseline (a re-implementation of the published SORT, not its code) ---


class KalmanFilter:
    """The part of filterpy's ``KalmanFilter`` that SORT uses, one track at a time."""

    def __init__(self, dim_x: int, dim_z: int) -> None:
        self.x = np.zeros((dim_x, 1))
        self.P = np.eye(dim_x)
        self.Q = np.eye(dim_x)
        self.F = np.eye(dim_x)
        self.H = np.zeros((dim_z, dim_x))
        self.R = np.eye(dim_z)
        self._I = np.eye(dim_x)

    def predict(self) -> None:
        self.x = np.dot(self.F, self.x)
        self.P = np.dot(np.dot(self.F, self.P), self.F.T) + self.Q

    def update(self, z: np.ndarray) -> None:
        y = z - np.dot(self.H, self.x)
        PHT = np.dot(self.P, self.H.T)
        S = np.dot(self.H, PHT) + self.R
        K = np.dot(PHT, np.linalg.inv(S))
        self.x = self.x + np.dot(K, y)
        I_KH = self._I - np.dot(K, self.H)
        self.P = np.dot(np.dot(I_KH, self.P), I_KH.T) + np.dot(np.dot(K, self.R), K.T)


def _bbox_to_z(bbox: np.ndarray) -> np.ndarray:
    w = bbox[2] - bbox[0]
    h = bbox[3] - bbox[1]
    return np.array([bbox[0] + w / 2.0, bbox[1] + h / 2.0, w * h, w / float(h)]).reshape((4, 1))


def _x_to_bbox(x: np.ndarray) -> np.ndarray:
    w = np.sqrt(x[2] * x[3])
    h = x[2] / w
    return np.array([x[0] - w / 2.0, x[1] - h / 2.0, x[0] + w / 2.0, x[1] + h / 2.0]).reshape(
        (1, 4)
    )


class KalmanBoxTracker:
    """One track, as the published ``KalmanBoxTracker``; ids come from the owning tracker."""

    def __init__(self, bbox: np.ndarray, track_id: int) -> None:
        self.kf = KalmanFilter(dim_x=7, dim_z=4)
        self.kf.F = np.array(
            [
                [1, 0, 0, 0, 1, 0, 0],
                [0, 1, 0, 0, 0, 1, 0],
                [0, 0, 1, 0, 0, 0, 1],
                [0, 0, 0, 1, 0, 0, 0],
                [0, 0, 0, 0, 1, 0, 0],
                [0, 0, 0, 0, 0, 1, 0],
                [0, 0, 0, 0, 0, 0, 1],
            ],
            dtype=float,
        )
        self.kf.H = np.eye(4, 7)
        self.kf.R[2:, 2:] *= 10.0
        self.kf.P[4:, 4:] *= 1000.0
        self.kf.P *= 10.0
        self.kf.Q[-1, -1] *= 0.01
        self.kf.Q[4:, 4:] *= 0.01
        self.kf.x[:4] = _bbox_to_z(bbox)
        self.time_since_update = 0
        self.id = track_id
        self.hits = 0
        self.hit_streak = 0
        self.age = 0

    def update(self, bbox: np.ndarray) -> None:
        self.time_since_update = 0
        self.hits += 1
        self.hit_streak += 1
        self.kf.update(_bbox_to_z(bbox))

    def predict(self) -> np.ndarray:
        if (self.kf.x[6] + self.kf.x[2]) <= 0:
            self.kf.x[6] *= 0.0
        self.kf.predict()
        self.age += 1
        if self.time_since_update > 0:
            self.hit_streak = 0
        self.time_since_update += 1
        return _x_to_bbox(self.kf.x)

    def get_state(self) -> np.ndarray:
        return _x_to_bbox(self.kf.x)


def _iou_batch(bb_test: np.ndarray, bb_gt: np.ndarray) -> np.ndarray:
    bb_gt = np.expand_dims(bb_gt, 0)
    bb_test = np.expand_dims(bb_test, 1)
    xx1 = np.maximum(bb_test[..., 0], bb_gt[..., 0])
    yy1 = np.maximum(bb_test[..., 1], bb_gt[..., 1])
    xx2 = np.minimum(bb_test[..., 2], bb_gt[..., 2])
    yy2 = np.minimum(bb_test[..., 3], bb_gt[..., 3])
    w = np.maximum(0.0, xx2 - xx1)
    h = np.maximum(0.0, yy2 - yy1)
    wh = w * h
    return wh / (
        (bb_test[..., 2] - bb_test[..., 0]) * (bb_test[..., 3] - bb_test[..., 1])
        + (bb_gt[..., 2] - bb_gt[..., 0]) * (bb_gt[..., 3] - bb_gt[..., 1])
        - wh
    )


def _associate(
    detections: np.ndarray, trackers: np.ndarray, iou_threshold: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if len(trackers) == 0:
        return np.empty((0, 2), dtype=int), np.arange(len(detections)), np.empty((0, 5), int)
    iou = _iou_batch(detections, trackers)
    if min(iou.shape) > 0:
        a = (iou > iou_threshold).astype(np.int32)
        if a.sum(1).max() == 1 and a.sum(0).max() == 1:
            matched_indices = np.stack(np.where(a), axis=1)
        else:
            x, y = linear_sum_assignment(-iou)
            matched_indices = np.array(list(zip(x, y, strict=True)))
    else:
        matched_indices = np.empty(shape=(0, 2))
    unmatched_detections = [d for d in range(len(detections)) if d not in matched_indices[:, 0]]
    unmatched_trackers = [t for t in range(len(trackers)) if t not in matched_indices[:, 1]]
    matches = []
    for m in matched_indices:
        if iou[m[0], m[1]] < iou_threshold:
            unmatched_detections.append(m[0])
            unmatched_trackers.append(m[1])
        else:
            matches.append(m.reshape(1, 2))
    out = np.concatenate(matches, axis=0) if matches else np.empty((0, 2), dtype=int)
    return out, np.array(unmatched_detections), np.array(unmatched_trackers)


class ReferenceSort:
    """The published ``Sort`` class, re-implemented; ids restart at 1 per instance."""

    def __init__(self, max_age: int = 1, min_hits: int = 3, iou_threshold: float = 0.3) -> None:
        self.max_age = max_age
        self.min_hits = min_hits
        self.iou_threshold = iou_threshold
        self.trackers: list[KalmanBoxTracker] = []
        self.frame_count = 0
        self.count = 0

    def update(self, dets: np.ndarray) -> np.ndarray:
        self.frame_count += 1
        trks = np.zeros((len(self.trackers), 5))
        to_del = []
        ret = []
        for t, trk in enumerate(trks):
            pos = self.trackers[t].predict()[0]
            trk[:] = [pos[0], pos[1], pos[2], pos[3], 0]
            if np.any(np.isnan(pos)):
                to_del.append(t)
        trks = np.ma.compress_rows(np.ma.masked_invalid(trks))
        for t in reversed(to_del):
            self.trackers.pop(t)
        matched, unmatched_dets, _ = _associate(dets, trks, self.iou_threshold)
        for m in matched:
            self.trackers[m[1]].update(dets[m[0], :])
        for i in unmatched_dets:
            self.count += 1
            self.trackers.append(KalmanBoxTracker(dets[i, :], self.count))
        i = len(self.trackers)
        for trk in reversed(self.trackers):
            d = trk.get_state()[0]
            if (trk.time_since_update < 1) and (
                trk.hit_streak >= self.min_hits or self.frame_count <= self.min_hits
            ):
                ret.append(np.concatenate((d, [trk.id])).reshape(1, -1))
            i -= 1
            if trk.time_since_update > self.max_age:
                self.trackers.pop(i)
        if len(ret) > 0:
            return np.concatenate(ret)
        return np.empty((0, 5))


def reference_track(
    frame: np.ndarray, xyxy: np.ndarray, max_age: int = 1, min_hits: int = 3, iou: float = 0.3
) -> tuple[str, float]:
    """Run the baseline over one sequence; returns (SORT track text, tracking-loop seconds)."""
    tracker = ReferenceSort(max_age, min_hits, iou)
    seq = np.column_stack([frame, xyxy, np.ones(len(frame))])
    lines = []
    loop_s = 0.0
    for f in range(1, int(frame.max()) + 1):
        dets = seq[seq[:, 0] == f, 1:6]
        t0 = time.perf_counter()
        out = tracker.update(dets)
        loop_s += time.perf_counter() - t0
        lines.extend(
            "%d,%d,%.2f,%.2f,%.2f,%.2f,1,-1,-1,-1\n"  # noqa: UP031 - the published format
            % (f, d[4], d[0], d[1], d[2] - d[0], d[3] - d[1])
            for d in out
        )
    return "".join(lines), loop_s


# --- the benchmark ---


def ours_track(frame: np.ndarray, xyxy: np.ndarray) -> tuple[str, float]:
    """Run our SORT over one sequence; returns (track text, tracking-loop seconds)."""
    from skyquery.engine.track import SortTracker, TrackParams, format_mot_tracks

    tracker = SortTracker(TrackParams())
    order = np.argsort(frame, kind="stable")
    fs = frame[order]
    frames = np.arange(1, int(frame.max()) + 1)
    lo = np.searchsorted(fs, frames, "left").tolist()
    hi = np.searchsorted(fs, frames, "right").tolist()
    chunks = [xyxy[order[a:b]] for a, b in zip(lo, hi, strict=True)]
    outs = []
    t0 = time.perf_counter()
    for c in chunks:
        outs.append(tracker.step(c))
    loop_s = time.perf_counter() - t0
    f_col = np.concatenate([np.full(len(o.ids), f) for f, o in zip(frames, outs, strict=True)])
    ids = np.concatenate([o.ids for o in outs])
    boxes = np.concatenate([o.xyxy for o in outs])
    return format_mot_tracks(f_col, ids, boxes), loop_s


def first_difference(ours: str, baseline: str) -> int | None:
    """The 1-based line at which two track texts first differ; None when identical."""
    if ours == baseline:
        return None
    a, b = ours.splitlines(keepends=True), baseline.splitlines(keepends=True)
    for k, (x, y) in enumerate(zip(a, b, strict=False)):
        if x != y:
            return k + 1
    return min(len(a), len(b)) + 1


def mota_scores(texts: dict[str, str]) -> dict[str, dict[str, float]]:
    """MOTA (motmetrics, IoU 0.5) of our tracks on every sequence with a ``gt/<seq>_gt.txt``."""
    import io

    import motmetrics as mm

    if not hasattr(np, "asfarray"):  # motmetrics 1.4.0 calls it; NumPy 2 removed it
        np.asfarray = lambda a, dtype=np.float64: np.asarray(a, dtype=dtype)  # type: ignore[attr-defined]
    out: dict[str, dict[str, float]] = {}
    for name, text in texts.items():
        gt_file = DATA / "gt" / f"{name}_gt.txt"
        if not gt_file.is_file():
            continue
        gt = mm.io.loadtxt(str(gt_file), fmt="mot15-2D", min_confidence=1)
        ts = mm.io.loadtxt(io.StringIO(text), fmt="mot15-2D")
        acc = mm.utils.compare_to_groundtruth(gt, ts, "iou", distth=0.5)
        cols = ["mota", "recall", "precision", "num_switches"]
        r = mm.metrics.create().compute(acc, metrics=cols, name=name)
        out[name] = {c: float(r[c].iloc[0]) for c in cols}
    return out


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rich.console import Console
    from rich.table import Table

    from _common import results_path, target, write_results
    from skyquery.engine.track import read_mot

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer timing repetitions")
    args = ap.parse_args(argv)
    reps = 1 if args.quick else 5
    files = sorted((DATA / "det").glob("*/det.txt"))
    if len(files) != 11:
        raise SystemExit(f"expected 11 MOT15 sequences under {DATA / 'det'}, found {len(files)}")
    seqs = {f.parent.name: read_mot(f) for f in files}
    frames_total = sum(int(m.frame.max()) for m in seqs.values())
    ours_s: list[float] = []
    ref_s: list[float] = []
    per_seq: dict[str, dict[str, Any]] = {}
    texts: dict[str, str] = {}
    for r in range(reps):
        tot_o = tot_r = 0.0
        for name, mot in seqs.items():
            text_o, so = ours_track(mot.frame, mot.xyxy)
            text_r, sr = reference_track(mot.frame, mot.xyxy)
            line = first_difference(text_o, text_r)
            tot_o += so
            tot_r += sr
            if r == 0:
                texts[name] = text_o
                per_seq[name] = {
                    "frames": int(mot.frame.max()),
                    "rows": text_o.count("\n"),
                    "baseline_rows": text_r.count("\n"),
                    "identical": True,
                }
            if line is not None and per_seq[name]["identical"]:
                per_seq[name]["identical"] = False
                per_seq[name]["first_difference"] = {"repetition": r, "line": line}
        ours_s.append(tot_o)
        ref_s.append(tot_r)
    motas = mota_scores(texts)
    for name, m in motas.items():
        per_seq[name].update(m)
    fps_o = frames_total / statistics.median(ours_s)
    fps_r = frames_total / statistics.median(ref_s)
    ratio = fps_o / fps_r
    identical = sum(bool(s["identical"]) for s in per_seq.values())
    differ = [name for name, s in per_seq.items() if not s["identical"]]
    targets = [
        target("speedup vs per-track re-implementation", ratio, 3.0, "x", ">="),
        target(
            "fps vs 3x the published reference's quoted 1,900 fps",
            fps_o,
            3 * REFERENCE_FPS_QUOTED,
            "frames/s",
            ">=",
        ),
        target("sequences with identical output", identical, len(seqs), "sequences", "=="),
    ]
    table = Table(title=f"SORT on MOT15 train ({frames_total} frames, {reps} reps, median)")
    for col in ("tracker", "loop s", "frames/s"):
        table.add_column(col)
    table.add_row(
        "per-track baseline (re-implementation)", f"{statistics.median(ref_s):.3f}", f"{fps_r:,.0f}"
    )
    table.add_row("skyquery vectorised", f"{statistics.median(ours_s):.3f}", f"{fps_o:,.0f}")
    con = Console()
    con.print(table)
    con.print(f"speed-up {ratio:.2f}x; outputs identical on {identical} of {len(seqs)} sequences")
    for name in differ:
        where = per_seq[name]["first_difference"]
        con.print(
            f"[red]{name}: our output differs from the per-track baseline at line "
            f"{where['line']} (repetition {where['repetition']})[/red]"
        )
    for name, m in motas.items():
        con.print(
            f"{name}: MOTA {m['mota']:.4f} (recall {m['recall']:.3f}, precision "
            f"{m['precision']:.3f}, {m['num_switches']:.0f} switches) against gt/{name}_gt.txt"
        )
    con.print(
        "baseline = a per-track re-implementation of the published SORT written in this "
        "script, not the published code"
    )
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.barh(["per-track baseline\n(re-implementation)", "skyquery vectorised"], [fps_r, fps_o])
    ax.axvline(3 * REFERENCE_FPS_QUOTED, ls="--", c="k", lw=1, label="3 x quoted 1,900 fps")
    ax.set_xlabel("frames / s (tracking loop, MOT15 train, 11 sequences)")
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(results_path("track", ".png"), dpi=120)
    out = write_results(
        "track",
        quick=args.quick,
        targets=targets,
        frames=frames_total,
        repetitions=reps,
        loop_s={"ours": ours_s, "baseline": ref_s},
        fps={"ours": fps_o, "baseline": fps_r},
        baseline=(
            "per-track re-implementation of the published SORT (filterpy-style KalmanFilter "
            "per track), written in bench/track.py; not the published code"
        ),
        reference_fps_quoted=REFERENCE_FPS_QUOTED,
        sequences=per_seq,
    )
    con.print(f"wrote {out}")
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())
