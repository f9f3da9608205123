"""The executor's append path and its incremental state: chunks per batch, sorted merges."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _engine_world import parking_world, rows

from skyquery.engine import parse_project
from skyquery.engine.context import MemoryState
from skyquery.engine.dataframes import Detections, Sequences, merge_sorted
from skyquery.engine.dataframes.serialise import unpack_frames
from skyquery.engine.execute import STATE_PREFIX, Executor
from skyquery.engine.plan import plan_project

PROGRAM = """\
cars = ObjectDetection(Video, 'groundtruth')
car_traj = ObjectTracking(cars)
stopped = Select(car_traj, displacement < 3)
parked = Select(Merge(stopped), duration > 120)
"""


class _Recording(MemoryState):
    """A memory state store that remembers the keys written since the last reset."""

    def __init__(self) -> None:
        super().__init__()
        self.written: list[str] = []

    def put(self, key: str, value: bytes) -> None:
        self.written.append(key)
        super().put(key, value)


def _dets(ids: list[int]) -> Detections:
    return Detections.from_columns(
        id=ids, flight_id="f", frame_idx=list(range(len(ids))), t=[float(i) for i in ids],
        x_m=[float(i) for i in ids], y_m=0.0, length_m=1.0, width_m=1.0,
    )  # fmt: skip


def test_merge_sorted_interleaves_two_runs_by_id() -> None:
    """Ids [1, 5, 9] and [3, 4, 10] merge to [1, 3, 4, 5, 9, 10], rows kept whole."""
    m = merge_sorted(_dets([1, 5, 9]), _dets([3, 4, 10]))
    assert isinstance(m, Detections)
    assert m.id.tolist() == [1, 3, 4, 5, 9, 10]
    assert m.x_m.tolist() == [1.0, 3.0, 4.0, 5.0, 9.0, 10.0]
    assert m.frame_idx.tolist() == [0, 0, 1, 1, 2, 2]


def test_merge_sorted_reorders_sequences_over_one_pool() -> None:
    """Sequences 20 [ids 1, 2] and 40 [3] then 30 [7, 8]: ids 20, 30, 40, members intact."""
    a = Sequences.from_lists([20, 40], [[0, 1], [2]], _dets([1, 2, 3]))
    b = Sequences.from_lists([30], [[0, 1]], _dets([7, 8]))
    m = merge_sorted(a, b)
    assert isinstance(m, Sequences)
    assert m.id.tolist() == [20, 30, 40] and m.length.tolist() == [2, 2, 1]
    assert m.detections.id[m.members].tolist() == [1, 2, 7, 8, 3]


def test_append_nodes_save_one_chunk_per_batch() -> None:
    """Batch 3 writes the detection node's third chunk, holding flight f2's 120 rows only,
    and the meta record last; a restart reads the three chunks back as the full output."""
    plan = plan_project(parse_project([("p.sky", PROGRAM)]))
    ctx = parking_world()
    st = _Recording()
    ctx.state = st
    ex = Executor(plan, ctx)
    ex.run_batch(["f0"])
    ex.run_batch(["f1"])
    st.written.clear()
    ex.run_batch(["f2"])
    det_key = next(n.key for n in plan.nodes if n.op == "ObjectDetection")
    mine = [k for k in st.written if k.startswith(f"{STATE_PREFIX}{det_key}/")]
    assert mine == [f"{STATE_PREFIX}{det_key}/b3"]
    assert st.written[-1] == STATE_PREFIX + "meta"
    chunk = unpack_frames(st.data[mine[0]], 1)[0]
    assert len(chunk) == 120 and set(chunk.flight_id.tolist()) == {"f2"}
    again = Executor(plan, ctx)
    cars = again.frame("cars")
    assert isinstance(cars, Detections) and len(cars) == 360
    assert np.all(np.diff(cars.id) > 0)
    assert rows(again.frame("parked")) == rows(ex.frame("parked"))


def test_unchanged_outputs_are_not_rewritten() -> None:
    """A batch with no new flight writes only the meta record."""
    plan = plan_project(parse_project([("p.sky", PROGRAM)]))
    ctx = parking_world()
    st = _Recording()
    ctx.state = st
    ex = Executor(plan, ctx)
    ex.run_batch(["f0", "f1"])
    st.written.clear()
    ex.run_batch(["f1"])
    assert st.written == [STATE_PREFIX + "meta"]
