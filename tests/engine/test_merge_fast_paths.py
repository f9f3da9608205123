"""Merge's and Select's fast paths give exactly what the plain ones give."""

from __future__ import annotations

import numpy as np
import shapely

from skyquery.engine.dataframes import Detections, Footprints, Sequences
from skyquery.engine.ops._common import take_rows
from skyquery.engine.ops.merge import _group, _Visibility
from skyquery.engine.ops.select import Select, SelectParams
from skyquery.engine.tables import Comparison


def _strip() -> tuple[Footprints, np.ndarray]:
    rng = np.random.default_rng(7)
    n = 300
    cx = np.cumsum(rng.normal(0.5, 1.0, n))
    polys = np.asarray([shapely.box(x - 10, -10, x + 10, 10) for x in cx], dtype=object)
    return Footprints(np.full(n, "f", object), np.arange(n), np.arange(n) * 0.2, polys), cx


def test_visibility_single_query_equals_frame_by_frame() -> None:
    """The one-query path agrees with a frame-by-frame containment check."""
    foot, cx = _strip()
    vis = _Visibility(foot)
    rng = np.random.default_rng(8)
    q = 200
    x = rng.uniform(cx.min() - 15, cx.max() + 15, q)
    boxes = np.column_stack([x - 1, np.full(q, -2.0), x + 1, np.full(q, 2.0)])
    t0 = rng.uniform(0, 60, q)
    t1 = t0 + rng.uniform(-5, 30, q)
    got = [vis.seen(boxes[k], float(t0[k]), float(t1[k])) for k in range(q)]
    want = []
    for k in range(q):
        frames = (foot.t >= t0[k]) & (foot.t < t1[k])
        want.append(bool(any(shapely.contains(foot.polygon[frames], shapely.box(*boxes[k])))))
    assert got == want
    assert 0 < sum(want) < q


def test_visibility_single_query_window_edges() -> None:
    """t0 is inside the window and t1 is not; an empty window sees nothing."""
    polys = np.asarray([shapely.box(0, 0, 10, 10), shapely.box(100, 0, 110, 10)], dtype=object)
    vis = _Visibility(
        Footprints(np.full(2, "f", object), np.arange(2), np.array([1.0, 2.0]), polys)
    )
    box = np.array([1.0, 1.0, 2.0, 2.0])
    assert vis.seen(box, 1.0, 1.5) is True
    assert vis.seen(box, 0.0, 1.0) is False
    assert vis.seen(box, 1.5, 3.0) is False
    assert vis.seen(np.array([9.0, 1.0, 11.0, 2.0]), 0.0, 3.0) is False  # half outside


def _pool(t: list[float], frame_idx: list[int]) -> Detections:
    n = len(t)
    return Detections.from_columns(
        flight_id="f", frame_idx=frame_idx, t=t, x_m=np.arange(n, dtype=float), y_m=0.0,
        length_m=1.0, width_m=1.0,
    )  # fmt: skip


def test_group_orders_merged_members_by_time() -> None:
    """Hand case: label 5 gets members out of time order and a tie; 3 is left as is."""
    pool = _pool([0.0, 1.0, 2.0, 5.0, 3.0, 3.0], [0, 1, 2, 5, 3, 3])
    labels = np.array([5, 3, 5, 5, 5, 3], dtype=np.int64)
    index = np.array([3, 1, 4, 5, 0, 2], dtype=np.int64)
    s = _group(labels, index, pool)
    assert s.id.tolist() == [3, 5]
    assert s.offsets.tolist() == [0, 2, 6]
    # Label 5: t 0 (row 0), then the tie at t 3 in index order (4, 5), then t 5 (row 3).
    assert s.members.tolist() == [1, 2, 0, 4, 5, 3]


def test_group_equals_from_labels_on_random_input() -> None:
    """Random labels, times with ties, and empty input: identical CSR to from_labels."""
    rng = np.random.default_rng(3)
    n = 2000
    pool = _pool(rng.integers(0, 50, n).astype(float).tolist(), rng.integers(0, 3, n).tolist())
    for _ in range(5):
        index = rng.permutation(n)[:1500].astype(np.int64)
        labels = np.sort(rng.integers(0, 300, 1500)).astype(np.int64)
        labels[1200:] = rng.integers(0, 400, 300)
        want = Sequences.from_labels(labels, index, pool)
        got = _group(labels, index, pool)
        assert got.id.tolist() == want.id.tolist()
        assert got.offsets.tolist() == want.offsets.tolist()
        assert got.members.tolist() == want.members.tolist()
    e = np.zeros(0, np.int64)
    assert len(_group(e, e, pool)) == 0


def _ten() -> Sequences:
    # Ten sequences of 1..10 detections (55 in the pool); durations 0..9 s.
    lengths = np.arange(1, 11)
    t = np.concatenate([np.arange(k, dtype=float) for k in lengths])
    pool = _pool(t.tolist(), t.astype(int).tolist())
    ids = np.repeat(np.arange(100, 110), lengths)
    return Sequences.from_labels(ids, np.arange(55), pool)


def test_take_rows_shares_a_pool_it_mostly_keeps() -> None:
    """Rows holding >= 80% of the pool keep it; fewer compact it; the rows are the same."""
    s = _ten()
    most = np.arange(3, 10)  # 4 + ... + 10 = 49 of 55 detections
    shared = take_rows(s, most)
    assert shared.detections is s.detections
    assert shared.members.tolist() == list(range(6, 55))
    assert shared.to_arrow().to_pylist() == s[most].to_arrow().to_pylist()
    few = np.array([9, 0])  # 11 of 55
    compact = take_rows(s, few)
    assert len(compact.detections) == 11 and compact.id.tolist() == [109, 100]
    assert compact.to_arrow().to_pylist() == s[few].to_arrow().to_pylist()


def test_select_keeps_a_pool_it_mostly_keeps() -> None:
    """duration > 2 keeps 7 of 10 sequences (49 of 55 detections) over the same pool."""
    s = _ten()
    out = Select(SelectParams(Comparison("duration", ">", 2.0))).run(None, s)
    assert out.id.tolist() == list(range(103, 110))
    assert out.detections is s.detections
    assert out.duration_s.tolist() == [3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]


def test_visibility_many_equals_one_by_one() -> None:
    """The blocked visibility test agrees with a frame-by-frame check on random queries."""
    rng = np.random.default_rng(1)
    n = 300
    cx = np.cumsum(rng.normal(0.5, 1.0, n))
    polys = np.asarray([shapely.box(x - 10, -10, x + 10, 10) for x in cx], dtype=object)
    foot = Footprints(np.full(n, "f", object), np.arange(n), np.arange(n) * 0.2, polys)
    vis = _Visibility(foot)
    q = 200
    x = rng.uniform(cx.min() - 15, cx.max() + 15, q)
    boxes = np.column_stack([x - 1, np.full(q, -2.0), x + 1, np.full(q, 2.0)])
    t0 = rng.uniform(0, 60, q)
    t1 = t0 + rng.uniform(-5, 30, q)
    got = vis.seen_many(boxes, t0, t1)
    want = []
    for k in range(q):
        frames = (foot.t >= t0[k]) & (foot.t < t1[k])
        box = shapely.box(*boxes[k])
        want.append(bool(any(shapely.contains(polys[frames], box))))
    assert got.tolist() == want
    assert 0 < sum(want) < q
