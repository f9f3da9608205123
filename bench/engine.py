"""Claim: the parking program runs over >= 1,000,000 detections in <= 30 s, and folds in one
new 20-minute flight in <= 3 s, on 2 cores.

Data: ``synth_parking`` (``tests/engine/_synth_lot.py``), a synthetic lot generated column-wise
(no simulator rendering): 8 flights of 20 minutes at 5 fps, an hour apart, a lawn-mower
path with a 100 m x 56 m footprint (a 1080p, 63 degree camera at about 82 m) over 24 rows of
133 spots, 60 % occupied, about 120 cars in each frame (parked and driving along the aisles;
the issue's "100+ cars"), 0.1 m jitter and 2 % misses. The program
is ``examples/programs/parking.sky`` with the ``'groundtruth'`` model.

Timed, in one process:

* **whole**: a fresh executor, one batch of all flights;
* **incremental**: an executor that has processed all flights but the last, then the last
  flight as one batch (the time of that batch only);
* the per-operator seconds of both (``Executor.timings``);
* side by side, the tracking step alone on one flight: the reference loop
  (:func:`skyquery.engine.track.track`, per flight, as ObjectTracking ran before) and the
  batched SORT (``sort_flights``) that ObjectTracking runs now; their tracks must be equal
  (both with the published ``TrackParams()``; ObjectTracking's own world-metre defaults
  differ, see :class:`~skyquery.engine.ops.tracking.ObjectTrackingParams`).

The incremental batch computes only the new rows of the append operators (ObjectDetection,
ObjectTracking, Select on appended input) and keeps their full outputs as sorted runs,
merged when first read; the ``whole == incremental`` row check reads them after timing.

Peak memory is the process peak (the largest of ``ru_maxrss`` and the phases'), and per
phase (generate; whole run; incremental) the Linux ``VmHWM``, reset between phases; the
whole run's executor is dropped before the incremental one starts, so that each phase
holds one executor, as a server does. ``--quick`` runs 3 flights
of 5 minutes. Usage: ``python bench/engine.py [--quick]``; writes bench/results/engine.json
and engine.png.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "engine"))
from _synth_lot import SynthParams, synth_parking

from _common import results_path, target, write_results
from skyquery.engine import parse_project
from skyquery.engine.context import MemoryContext
from skyquery.engine.execute import Executor
from skyquery.engine.ops._common import flight_codes
from skyquery.engine.plan import plan_project
from skyquery.engine.track import TrackParams, track
from skyquery.engine.track.batch import sort_flights

ROOT = Path(__file__).resolve().parents[1]
PROGRAM = ROOT / "examples" / "programs" / "parking.sky"


def _peak_mib(*, reset: bool) -> float:
    """Peak RSS (VmHWM) since the last reset, MiB; NaN where /proc lacks it."""
    status = Path("/proc/self/status")
    if not status.exists():
        return float("nan")
    kb = next((int(x.split()[1]) for x in status.read_text().splitlines()
               if x.startswith("VmHWM:")), -1)  # fmt: skip
    if reset:
        with contextlib.suppress(OSError):
            Path("/proc/self/clear_refs").write_text("5")
    return kb / 1024.0 if kb >= 0 else float("nan")


def _groups(det: np.ndarray, tid: np.ndarray) -> list[tuple[int, ...]]:
    """Tracks as sorted tuples of detection rows (ids equal up to relabelling)."""
    order = np.lexsort((det, tid))
    d, t = det[order], tid[order]
    cuts = np.flatnonzero(np.diff(t)) + 1
    return sorted(tuple(g.tolist()) for g in np.split(d, cuts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 flights of 5 minutes")
    args = ap.parse_args()
    p = SynthParams(
        n_flights=3 if args.quick else 8,
        minutes=5.0 if args.quick else 20.0,
        footprint_m=(100.0, 56.0),
    )
    t0 = time.perf_counter()
    dets, foot = synth_parking(p)
    gen_s = time.perf_counter() - t0
    flights = [p.flight_id(k) for k in range(p.n_flights)]
    text = PROGRAM.read_text().replace("'car_model'", "'groundtruth'")
    plan = plan_project(parse_project([("parking.sky", text)]))
    names = {n.id: f"#{n.id} {n.op}" for n in plan.nodes}

    def ctx() -> MemoryContext:
        return MemoryContext.from_tables(dets, foot, bounds_m=p.bounds_m)

    gen_mib = _peak_mib(reset=True)
    ex = Executor(plan, ctx(), persist=False)
    t0 = time.perf_counter()
    whole = ex.run_batch(flights)
    whole_s = time.perf_counter() - t0
    whole_ops = {names[k]: v for k, v in ex.timings.items()}
    whole_rows = {k: len(v.frame) for k, v in whole.items()}
    parked = whole_rows["parked"]
    # One executor at a time: the whole run's outputs go before the incremental one starts.
    del ex, whole
    gc.collect()
    whole_mib = _peak_mib(reset=True)

    ex2 = Executor(plan, ctx(), persist=False)
    ex2.run_batch(flights[:-1])
    t0 = time.perf_counter()
    inc = ex2.run_batch(flights[-1:])
    inc_s = time.perf_counter() - t0
    inc_ops = {names[k]: v for k, v in ex2.timings.items()}
    same = all(whole_rows[k] == len(inc[k].frame) for k in whole_rows)
    del ex2, inc
    gc.collect()
    inc_mib = _peak_mib(reset=True)

    # The tracking step alone, on the last flight: reference loop vs batched SORT.
    last = dets[dets.flight_id == flights[-1]]
    xyxy = np.column_stack([last.xmin_m, last.ymin_m, last.xmax_m, last.ymax_m])
    tp = TrackParams()
    t0 = time.perf_counter()
    ref = track(last.frame_idx, xyxy, tp, first_frame=int(last.frame_idx.min()))
    ref_s = time.perf_counter() - t0
    code, _ = flight_codes(last.flight_id)
    t0 = time.perf_counter()
    det, tid = sort_flights(code, last.frame_idx, xyxy, tp)
    ours_s = time.perf_counter() - t0
    if _groups(ref.det, ref.ids) != _groups(det, tid):
        raise SystemExit("batched SORT differs from the reference loop: stopping")
    peaks = {"generate": gen_mib, "whole run": whole_mib, "incremental": inc_mib}
    # ru_maxrss restarts with each VmHWM reset: the process peak is the largest phase's.
    rss_now = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    peak_mib = max(rss_now, *(v for v in peaks.values() if v == v))

    n_det = len(dets)
    targets = [
        target("detections", n_det, 1_000_000, "rows", ">="),
        target("whole run", whole_s, 30.0, "s", "<="),
        target("incremental, one new flight", inc_s, 3.0, "s", "<="),
    ]
    rows = [
        ("detections", f"{n_det:,}"),
        ("flights x minutes", f"{p.n_flights} x {p.minutes:g}"),
        ("detections per frame", f"{n_det / len(foot):.1f}"),
        ("generate (s)", f"{gen_s:.2f}"),
        ("whole run (s)", f"{whole_s:.2f}"),
        ("incremental, last flight (s)", f"{inc_s:.2f}"),
        ("one-flight SORT, reference loop (s)", f"{ref_s:.2f}"),
        ("one-flight SORT, batched (s)", f"{ours_s:.2f}"),
        ("peak memory (MiB)", f"{peak_mib:.0f}"),
        *((f"  peak RSS during {k} (MiB)", f"{v:.0f}") for k, v in peaks.items()),
        ("parked sequences", f"{parked}"),
        ("whole == incremental row counts", str(same)),
    ]
    w = max(len(a) for a, _ in rows)
    for a, b in rows:
        print(f"{a:<{w}}  {b}")
    print("\nper operator (s): whole / incremental")
    for k in whole_ops:
        print(f"  {k:<24} {whole_ops[k]:7.2f} {inc_ops[k]:7.2f}")
    for t in targets:
        print(f"target {t['name']}: {t['value']:.4g} {t['compare']} {t['goal']:g} {t['unit']}"
              f" -> {'met' if t['met'] else 'NOT met'}")  # fmt: skip

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    keys = list(whole_ops)
    y = np.arange(len(keys))
    ax.barh(y - 0.2, [whole_ops[k] for k in keys], 0.4, label=f"whole ({whole_s:.1f} s)")
    ax.barh(y + 0.2, [inc_ops[k] for k in keys], 0.4, label=f"incremental ({inc_s:.1f} s)")
    ax.set_yticks(y, keys)
    ax.invert_yaxis()
    ax.set_xlabel("seconds")
    ax.set_title(f"parking program, {n_det:,} detections")
    ax.legend()
    fig.tight_layout()
    fig.savefig(results_path("engine", ".png"), dpi=100)
    out = write_results(
        "engine",
        quick=args.quick,
        targets=targets,
        detections=n_det,
        flights=p.n_flights,
        minutes=p.minutes,
        whole_s=whole_s,
        incremental_s=inc_s,
        whole_ops_s=whole_ops,
        incremental_ops_s=inc_ops,
        sort_reference_one_flight_s=ref_s,
        sort_batched_one_flight_s=ours_s,
        peak_rss_mib=peak_mib,
        peak_rss_phase_mib=peaks,
        parked=parked,
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
