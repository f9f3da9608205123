"""The delta paths (Select/ToMatrix update_delta, Merge's growing pool and segment grouping,
exact row keys) give exactly what recomputing gives."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _synth_lot import SynthParams, synth_parking

from skyquery.engine import parse_project
from skyquery.engine.context import MemoryContext
from skyquery.engine.dataframes import Detections, Sequences, diff
from skyquery.engine.execute import Executor
from skyquery.engine.ops.detection import detection_ids
from skyquery.engine.ops.merge import _group, _group_segments, _GrowingPool
from skyquery.engine.ops.select import Select
from skyquery.engine.ops.to_matrix import ToMatrix
from skyquery.engine.plan import plan_project

ROOT = Path(__file__).resolve().parents[2]


def _pool(t: list[float], fid: str = "f") -> Detections:
    n = len(t)
    return Detections.from_columns(
        id=detection_ids(fid, n), flight_id=fid, frame_idx=np.arange(n), t=t,
        x_m=np.arange(n, dtype=float), y_m=0.0, length_m=1.0, width_m=1.0,
        extra={"object_id": np.arange(n)},
    )  # fmt: skip


def test_diff_sees_a_change_in_ids_near_two_to_the_61() -> None:
    """Two sequences whose ids differ by 1 near 2**61 (not exact as floats) stay apart."""
    pool = _pool([0.0, 1.0, 2.0, 3.0])
    base = int(detection_ids("f", 1)[0])
    assert base > 2**53
    prev = Sequences.from_labels(np.array([base, base, base + 1, base + 1]), np.arange(4), pool)
    cur = Sequences.from_labels(np.array([base, base, base + 1, base + 2]), np.arange(4), pool)
    new, kept_all = diff(prev, cur)
    assert new.id.tolist() == [base + 1, base + 2]
    assert kept_all is False


def test_growing_pool_appends_in_place_and_keeps_earlier_views() -> None:
    """A second extend writes after the first view (same buffer), which is left unchanged."""
    gp = _GrowingPool()
    a = gp.extend(Detections.empty(), _pool([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]))
    assert len(a) == 8 and a.extra == {}  # concat keeps only the columns all parts have
    b = gp.extend(a, _pool([8.0, 9.0], "g"))
    assert b.t.tolist() == [float(k) for k in range(10)]
    assert b.t.base is a.t.base  # in place: the same buffer
    assert a.t.tolist() == [float(k) for k in range(8)] and len(a) == 8
    c = gp.extend(a, _pool([20.0], "h"))  # not the last view handed out: a copy
    assert c.t.base is not b.t.base and c.t.tolist()[-1] == 20.0
    assert b.t.tolist()[-2:] == [8.0, 9.0]
    assert b.flight_id.tolist()[-2:] == ["g", "g"]


def test_group_segments_equals_group_with_a_join_out_of_time_order() -> None:
    """Grouping whole sequences equals grouping members, re-sorting a group joined late."""
    pool = _pool([0.0, 1.0, 2.0, 5.0, 6.0, 1.5, 7.0, 8.0])
    prev = Sequences.from_labels(np.array([10, 10, 10, 20, 20]), np.arange(5), pool)
    # New sequences: rows 5 (t 1.5, joins 10 out of order), 6-7 (joins 20), own id 30.
    new_pool = pool  # members index the same pool; base 0
    new = Sequences(np.array([30, 40]), np.array([0, 1, 3]), np.array([5, 6, 7]), new_pool)
    label = np.array([10, 20, 10, 40])
    got = _group_segments(prev, new, label, 0, pool)
    lengths = np.concatenate([prev.length, new.length])
    want = _group(np.repeat(label, lengths), np.concatenate([prev.members, new.members]), pool)
    assert got.id.tolist() == want.id.tolist() == [10, 20, 40]
    assert got.offsets.tolist() == want.offsets.tolist() == [0, 4, 6, 8]
    assert got.members.tolist() == want.members.tolist() == [0, 1, 5, 2, 3, 4, 6, 7]


def test_one_batch_equals_flight_by_flight_on_the_synthetic_lot() -> None:
    """The parking program (plus CountNew) on 3 flights: one batch equals 3, row for row,
    and the delta paths of Select and ToMatrix are the ones taken."""
    p = SynthParams(n_flights=3, minutes=2.0, pairs=4, columns=40, footprint_m=(60.0, 34.0))
    dets, foot = synth_parking(p)
    flights = [p.flight_id(k) for k in range(p.n_flights)]
    text = (ROOT / "examples/programs/parking.sky").read_text()
    text = text.replace("'car_model'", "'groundtruth'") + "\nnew = ToMatrix(parked, CountNew)\n"
    plan = plan_project(parse_project([("parking.sky", text)]))
    taken: list[str] = []
    sel, tm = Select.update_delta, ToMatrix.update_delta

    def sel_spy(self, *a):  # type: ignore[no-untyped-def]
        out = sel(self, *a)
        taken.append("Select" if out is not None else "-")
        return out

    def tm_spy(self, *a):  # type: ignore[no-untyped-def]
        out = tm(self, *a)
        taken.append("ToMatrix" if out is not None else "-")
        return out

    Select.update_delta, ToMatrix.update_delta = sel_spy, tm_spy  # type: ignore[method-assign]
    try:
        ctx = MemoryContext.from_tables(dets, foot, bounds_m=p.bounds_m)
        whole = Executor(plan, ctx, persist=False).run_batch(flights)
        ex = Executor(plan, MemoryContext.from_tables(dets, foot, bounds_m=p.bounds_m),
                      persist=False)  # fmt: skip
        for f in flights:
            inc = ex.run_batch([f])
    finally:
        Select.update_delta, ToMatrix.update_delta = sel, tm  # type: ignore[method-assign]
    assert "Select" in taken and "ToMatrix" in taken
    for name in ("parked", "raw", "new", "spots"):
        a, b = whole[name].frame.to_arrow(), inc[name].frame.to_arrow()
        assert a.column_names == b.column_names
        for c in a.column_names:
            x = a.column(c).to_numpy(zero_copy_only=False)
            y = b.column(c).to_numpy(zero_copy_only=False)
            if x.dtype.kind == "f":
                assert np.array_equal(x, y, equal_nan=True), (name, c)
            else:
                assert a.column(c).equals(b.column(c)), (name, c)
    assert len(whole["parked"].frame) > 0 and whole["raw"].frame.value.sum() > 0
