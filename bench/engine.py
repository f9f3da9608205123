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
* **incremental**: an executor that has processed all flights but the last, one batch per
  flight, then the last flight as one batch (the time of that batch only);
* the per-operator seconds of both (``Executor.timings``);
* side by side, the tracking step alone on one flight: the reference loop
  (:func:`skyquery.engine.track.track`, per flight, as ObjectTracking ran before) and the
  batched SORT (``sort_flights``) that ObjectTracking runs now; their tracks must be equal
  (both with the published ``TrackParams()``; ObjectTracking's own world-metre defaults
  differ, see :class:`~skyquery.engine.ops.tracking.ObjectTrackingParams`).

The targets are on wall-clock seconds; the process's CPU seconds of both runs are written
beside them (``cpu_s``: on a shared machine they show the work when other jobs stretch the
wall time; threads would count twice). Every flight's batch is timed too
(``incremental_every_batch_s``; the first starts from nothing): a batch in which Merge's
pool doubles its capacity copies the pool once
(:class:`~skyquery.engine.ops.merge._GrowingPool`), so batches differ by more than their
flights do. The incremental batch computes only the new rows of the append operators
(ObjectDetection, ObjectTracking, Select on appended input) and keeps their full outputs as
sorted runs, merged when first read. Two checks are targets, computed after timing and
written either way (the script then exits non-zero when one fails): every named dataframe
after the flight-by-flight batches equals the one batch over all flights, column for column
(compared by a digest of its Arrow columns, so that one executor is held at a time), and
the batched SORT's tracks equal the reference loop's.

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
import hashlib
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "engine"))
from _synth_lot import SynthParams, synth_parking

from _common import results_path, target, write_results
from skyquery.engine import parse_project
from skyquery.engine.context import MemoryContext
from skyquery.engine.dataframes import Frame
from skyquery.engine.execute import Executor, Output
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


def _hash_array(h: hashlib._Hash, a: pa.Array) -> None:
    """Feed one Arrow array's values (not its buffer layout) to ``h``; NaNs and signed
    zeros are made equal, as ``np.array_equal(..., equal_nan=True)`` does."""
    if pa.types.is_dictionary(a.type):
        a = a.dictionary_decode()
    h.update(f"{a.type}|{len(a)}|{a.null_count}|".encode())
    if a.null_count:
        h.update(np.asarray(a.is_null().to_numpy(zero_copy_only=False)).tobytes())
    if pa.types.is_list(a.type) or pa.types.is_large_list(a.type):
        off = np.asarray(a.offsets.to_numpy(), dtype=np.int64)
        h.update((off - off[0]).tobytes())
        _hash_array(h, a.flatten())
    elif pa.types.is_fixed_size_list(a.type):
        _hash_array(h, a.flatten())
    elif pa.types.is_struct(a.type):
        for k in range(a.type.num_fields):
            _hash_array(h, a.field(k))
    elif pa.types.is_string(a.type) or pa.types.is_binary(a.type):
        _hash_array(h, a.cast(pa.large_binary()))
    elif pa.types.is_large_string(a.type) or pa.types.is_large_binary(a.type):
        off = np.frombuffer(a.buffers()[1], np.int64)[a.offset : a.offset + len(a) + 1]
        h.update((off - off[0]).tobytes())
        data = a.buffers()[2]
        h.update(b"" if data is None else memoryview(data)[off[0] : off[-1]])
    elif pa.types.is_floating(a.type):
        x = np.asarray(a.to_numpy(zero_copy_only=False), dtype=np.float64)
        h.update(np.where(np.isnan(x), np.nan, x + 0.0).tobytes())
    else:
        h.update(np.ascontiguousarray(a.to_numpy(zero_copy_only=False)).tobytes())


def _digest(frame: Frame) -> str:
    """A digest of a dataframe's columns and schema metadata (equal frames, equal digests)."""
    table = frame.to_arrow()
    h = hashlib.sha256(type(frame).__name__.encode())
    for k, v in sorted((table.schema.metadata or {}).items()):
        h.update(k + b"=" + v + b";")
    for name, col in zip(table.column_names, table.columns, strict=True):
        h.update(f"|{name}|".encode())
        _hash_array(h, col.combine_chunks())
    return h.hexdigest()


def _fingerprints(outputs: dict[str, Output]) -> dict[str, tuple[int, str]]:
    """Rows and digest of every named dataframe."""
    return {k: (len(o.frame), _digest(o.frame)) for k, o in outputs.items()}


def main() -> int:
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
    t0, c0 = time.perf_counter(), time.process_time()
    whole = ex.run_batch(flights)
    whole_s, whole_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    whole_ops = {names[k]: v for k, v in ex.timings.items()}
    whole_mib = _peak_mib(reset=False)  # before the digests below
    whole_fp = _fingerprints(whole)
    parked = whole_fp["parked"][0]
    # One executor at a time: the whole run's outputs go before the incremental one starts.
    del ex, whole
    gc.collect()
    _peak_mib(reset=True)

    ex2 = Executor(plan, ctx(), persist=False)
    batch_s = []  # every flight's batch (the first one starts from nothing)
    for f in flights[:-1]:
        t0 = time.perf_counter()
        ex2.run_batch([f])
        batch_s.append(time.perf_counter() - t0)
    t0, c0 = time.perf_counter(), time.process_time()
    inc = ex2.run_batch(flights[-1:])
    inc_s, inc_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    batch_s.append(inc_s)
    inc_ops = {names[k]: v for k, v in ex2.timings.items()}
    inc_mib = _peak_mib(reset=False)
    inc_fp = _fingerprints(inc)
    del ex2, inc
    gc.collect()
    _peak_mib(reset=True)
    compared = {
        k: {
            "rows_one_batch": whole_fp[k][0],
            "rows_flight_by_flight": inc_fp[k][0] if k in inc_fp else None,
            "equal": k in inc_fp and inc_fp[k] == whole_fp[k],
        }
        for k in whole_fp
    }
    compared.update(
        {k: {"rows_one_batch": None, "rows_flight_by_flight": inc_fp[k][0], "equal": False}
         for k in inc_fp if k not in whole_fp}
    )  # fmt: skip
    n_equal = sum(c["equal"] for c in compared.values())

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
    ref_tracks, our_tracks = set(_groups(ref.det, ref.ids)), set(_groups(det, tid))
    sort_check = {
        "reference_tracks": len(ref_tracks),
        "batched_tracks": len(our_tracks),
        "tracks_differing": len(ref_tracks ^ our_tracks),
    }
    peaks = {"generate": gen_mib, "whole run": whole_mib, "incremental": inc_mib}
    # ru_maxrss restarts with each VmHWM reset: the process peak is the largest phase's.
    rss_now = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    peak_mib = max(rss_now, *(v for v in peaks.values() if v == v))

    n_det = len(dets)
    targets = [
        target("detections", n_det, 1_000_000, "rows", ">="),
        target("whole run", whole_s, 30.0, "s", "<="),
        target("incremental, one new flight", inc_s, 3.0, "s", "<="),
        target("one batch equals flight by flight", n_equal, len(compared), "dataframes", "=="),
        target(
            "batched SORT equals the reference loop (tracks differing)",
            sort_check["tracks_differing"],
            0,
            "tracks",
            "==",
        ),
    ]
    rows = [
        ("detections", f"{n_det:,}"),
        ("flights x minutes", f"{p.n_flights} x {p.minutes:g}"),
        ("detections per frame", f"{n_det / len(foot):.1f}"),
        ("generate (s)", f"{gen_s:.2f}"),
        ("whole run (s)", f"{whole_s:.2f}"),
        ("incremental, last flight (s)", f"{inc_s:.2f}"),
        (
            "  CPU seconds of the whole run / the last flight",
            f"{whole_cpu_s:.2f} / {inc_cpu_s:.2f}",
        ),
        ("every flight's batch (s)", " ".join(f"{b:.2f}" for b in batch_s)),
        ("one-flight SORT, reference loop (s)", f"{ref_s:.2f}"),
        ("one-flight SORT, batched (s)", f"{ours_s:.2f}"),
        ("peak memory (MiB)", f"{peak_mib:.0f}"),
        *((f"  peak RSS during {k} (MiB)", f"{v:.0f}") for k, v in peaks.items()),
        ("parked sequences", f"{parked}"),
        ("dataframes equal, one batch vs flight by flight", f"{n_equal} of {len(compared)}"),
        ("tracks differing, batched SORT vs reference", f"{sort_check['tracks_differing']}"),
    ]
    w = max(len(a) for a, _ in rows)
    for a, b in rows:
        print(f"{a:<{w}}  {b}")
    for k, c in compared.items():
        if not c["equal"]:
            print(f"  {k}: one batch {c['rows_one_batch']} rows, flight by flight "
                  f"{c['rows_flight_by_flight']} rows, NOT equal")  # fmt: skip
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
        incremental_every_batch_s=batch_s,
        cpu_s={"whole": whole_cpu_s, "incremental": inc_cpu_s},
        load_avg_1_5_15_min=[round(v, 2) for v in os.getloadavg()],
        whole_ops_s=whole_ops,
        incremental_ops_s=inc_ops,
        sort_reference_one_flight_s=ref_s,
        sort_batched_one_flight_s=ours_s,
        peak_rss_mib=peak_mib,
        peak_rss_phase_mib=peaks,
        parked=parked,
        one_batch_vs_flight_by_flight={
            "batches": [[f] for f in flights],
            "dataframes_compared": len(compared),
            "dataframes_equal": n_equal,
            "compared_by": "sha256 of each dataframe's Arrow columns and schema metadata",
            "dataframes": compared,
        },
        sort_one_flight_check=sort_check,
    )
    print(f"wrote {out}")
    return 0 if n_equal == len(compared) and sort_check["tracks_differing"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
