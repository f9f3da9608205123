"""Operators on tiny hand-made tables with hand-computed answers."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _engine_world import HOUR, boxes_footprints

from skyquery.engine.context import BatchContext, MemoryContext, VideoBatch
from skyquery.engine.dataframes import Detections, Footprints, Matrix, Sequences
from skyquery.engine.ops import (
    Aggregate,
    Arithmetic,
    ConstRates,
    ForecastRates,
    Import,
    Join,
    Merge,
    ObjectDetection,
    ObjectTracking,
    Select,
    Thin,
    ToMatrix,
    TTLRates,
)
from skyquery.engine.ops.aggregate import AggregateParams
from skyquery.engine.ops.arith import ArithmeticParams
from skyquery.engine.ops.detection import (
    GroundTruthParams,
    GroundTruthSource,
    ObjectDetectionParams,
)
from skyquery.engine.ops.import_ import ImportParams
from skyquery.engine.ops.merge import MergeParams
from skyquery.engine.ops.rates import (
    ConstRatesParams,
    ForecastRatesParams,
    TTLRatesParams,
)
from skyquery.engine.ops.select import SelectParams
from skyquery.engine.ops.to_matrix import ToMatrixParams
from skyquery.engine.ops.tracking import ObjectTrackingParams
from skyquery.engine.registry import NoParams
from skyquery.engine.tables import Comparison, Logical
from skyquery.errors import ParamError
from skyquery.geo.grid import Grid


def _bctx(foot: Footprints, bounds: tuple[float, float, float, float], crops=None) -> BatchContext:  # type: ignore[no-untyped-def]
    ctx = MemoryContext.from_tables(Detections.empty(), foot, bounds_m=bounds, crops=crops)
    flights = tuple(dict.fromkeys(foot.flight_id.tolist()))
    t = foot.t
    return BatchContext(ctx, flights, flights, float(t.max()), float(t.min()))


def _points(
    flight: str, frames: list[int], t: list[float], x: list[float], y: list[float]
) -> Detections:
    return Detections.from_columns(
        flight_id=flight, frame_idx=frames, t=t, x_m=x, y_m=y, length_m=2.0, width_m=2.0
    )


# A 1 x 2 grid of 10 m cells. Frames 0-4 see cell 0, frames 5-9 cell 1, frames 10-14 cell 0.
TWO_CELLS = (0.0, 0.0, 20.0, 10.0)
RUN_FOOT = boxes_footprints(
    "f",
    [float(k) for k in range(15)],
    [(0, 0, 10, 10)] * 5 + [(10, 0, 20, 10)] * 5 + [(0, 0, 10, 10)] * 5,
)


def _two_run_sequences() -> Sequences:
    # Sequence 1 in cell 0 at frames 1, 2 and 13; sequence 2 in cell 0 at frames 11, 12.
    d = _points("f", [1, 2, 13, 11, 12], [1.0, 2.0, 13.0, 11.0, 12.0], [5.0] * 5, [5.0] * 5)
    return Sequences.from_lists([1, 2], [[0, 1, 2], [3, 4]], d)


@pytest.mark.parametrize(
    ("func", "values"),
    [("Count", [1.0, 2.0, 0.0]), ("CountNew", [1.0, 1.0, 0.0]), ("CountSum", [1.0, 2.0, 0.0])],
)
def test_to_matrix_two_runs_of_one_cell(func: str, values: list[float]) -> None:
    """A cell seen in two runs gives two rows at the run middles; the other cell one 0 row."""
    m = ToMatrix(ToMatrixParams(func, 10.0)).run(_bctx(RUN_FOOT, TWO_CELLS), _two_run_sequences())
    assert list(zip(m.i.tolist(), m.j.tolist(), m.t.tolist(), strict=True)) == [
        (0, 0, 2.0), (0, 0, 12.0), (0, 1, 7.0)
    ]  # fmt: skip
    assert m.value.tolist() == values


def test_to_matrix_unseen_cell_has_no_row() -> None:
    """A cell that no footprint covers has no row; a covered empty one has a 0 row."""
    foot = boxes_footprints("f", [0.0, 1.0], [(0, 0, 10, 10)] * 2)
    m = ToMatrix(ToMatrixParams("count", 10.0)).run(_bctx(foot, TWO_CELLS), Sequences.empty())
    assert (m.i.tolist(), m.j.tolist(), m.t.tolist(), m.value.tolist()) == ([0], [0], [0.5], [0.0])


def _three_tracks() -> Sequences:
    # Displacements 0, 2.5 and 10 m; durations 4, 1 and 2 s; lengths 3, 2, 2.
    d = _points(
        "f", [0, 2, 4, 0, 1, 0, 2], [0.0, 2.0, 4.0, 0.0, 1.0, 0.0, 2.0],
        [0.0, 1.0, 0.0, 5.0, 7.5, 20.0, 30.0], [0.0] * 7,
    )  # fmt: skip
    return Sequences.from_lists([10, 11, 12], [[0, 1, 2], [3, 4], [5, 6]], d)


@pytest.mark.parametrize(
    ("predicate", "kept"),
    [
        (Comparison("displacement", "<", 3.0), [10, 11]),
        (Comparison("duration", ">=", 2.0), [10, 12]),
        (Comparison("length", "==", 3.0), [10]),
        (Logical("or", Comparison("length", ">", 2), Comparison("displacement", ">", 5)), [10, 12]),
        (Logical("and", Comparison("displacement", "<", 3), Comparison("duration", "<", 2)), [11]),
    ],
)
def test_select_keeps_the_right_ids(predicate: Comparison, kept: list[int]) -> None:
    """Select on 3 tracks with known displacement, duration and length keeps the right ids."""
    out = Select(SelectParams(predicate)).run(None, _three_tracks())
    assert out.id.tolist() == kept


def test_select_compacts_the_pool() -> None:
    """The selected sequences keep exactly their own detections, in order."""
    out = Select(SelectParams(Comparison("length", "==", 2))).run(None, _three_tracks())
    assert out.detections.x_m.tolist() == [5.0, 7.5, 20.0, 30.0]
    assert out.displacement_m.tolist() == [2.5, 10.0]


def _grid22() -> Grid:
    return Grid((0.0, 0.0), 10.0, (2, 2))


def test_join_against_static_mask() -> None:
    """Only sequences with a detection in a non-zero cell of a static mask survive."""
    mask = Matrix.from_dense(_grid22(), [[0.0, 1.0], [0.0, 0.0]])  # cell (0, 1) only
    d = _points(
        "f", [0, 1, 0, 0], [0.0, 1.0, 0.0, 0.0], [5.0, 15.0, 5.0, 15.0], [5.0, 5.0, 15.0, 15.0]
    )
    seqs = Sequences.from_lists([1, 2, 3], [[0, 1], [2], [3]], d)
    assert Join(NoParams()).run(None, seqs, mask).id.tolist() == [1]


def test_join_time_varying_takes_nearest_observation() -> None:
    """In a time-varying matrix a detection takes its cell's observation nearest in time."""
    g = _grid22()
    m = Matrix(g, [0, 0], [0, 0], [0.0, 100.0], [0.0, 3.0])
    d = _points("f", [0, 1], [10.0, 90.0], [5.0, 5.0], [5.0, 5.0])
    seqs = Sequences.from_lists([1, 2], [[0], [1]], d)
    assert Join(NoParams()).run(None, seqs, m).id.tolist() == [2]


@pytest.mark.parametrize(
    ("func", "expected"),
    [("Sum", 6.0), ("Max", 4.0), ("Min", 0.0), ("Mean", 2.0), ("Count", 3.0), ("Last", 2.0)],
)
def test_aggregate_functions(func: str, expected: float) -> None:
    """Aggregate reduces a cell's observations (0, 4, 2 in time order) as named."""
    m = Matrix(_grid22(), [1, 1, 1], [0, 0, 0], [5.0, 1.0, 9.0], [4.0, 0.0, 2.0])
    out = Aggregate(AggregateParams(func.upper())).run(None, m)
    assert out.static and (out.i.tolist(), out.j.tolist(), out.value.tolist()) == (
        [1],
        [0],
        [expected],
    )


def test_priority_accumulates_and_resets() -> None:
    """Priority adds rates up (hours) since each cell was last seen; seeing a cell resets it."""
    # Cell 0 last seen at 14 h, cell 1 at 9 h; now is 14 h.
    foot = Footprints(RUN_FOOT.flight_id, RUN_FOOT.frame_idx, RUN_FOOT.t * HOUR, RUN_FOOT.polygon)
    bctx = _bctx(foot, TWO_CELLS)
    rates = ConstRates(ConstRatesParams(10.0)).run(bctx)
    out = Aggregate(AggregateParams("Priority")).run(bctx, rates)
    assert out.value.tolist() == [0.0, 5.0]
    # A time-varying rate is a step function: 2 from 9 h to 11 h, then 4 until 14 h.
    steps = Matrix(rates.grid, [0, 0], [1, 1], [9 * HOUR, 11 * HOUR], [2.0, 4.0])
    out = Aggregate(AggregateParams("Priority")).run(bctx, steps)
    assert out.value.tolist() == [2.0 * 2 + 4.0 * 3]


def test_thin_blob_becomes_one_cell() -> None:
    """Thin of a 3x3 blob leaves its centre cell only."""
    g = Grid((0.0, 0.0), 1.0, (5, 5))
    dense = np.zeros((5, 5))
    dense[1:4, 1:4] = 1.0
    out = Thin(NoParams()).run(None, Matrix.from_dense(g, dense))
    assert out.to_dense().sum() == 1.0 and out.to_dense()[2, 2] == 1.0
    assert len(out) == 25


def test_arithmetic_static_broadcasts_over_time() -> None:
    """A static matrix broadcasts over a time-varying one; comparisons give 1 or 0."""
    g = _grid22()
    counts = Matrix(g, [0, 0, 1], [0, 0, 1], [1.0, 2.0, 1.0], [3.0, 1.0, 5.0])
    caps = Matrix.from_dense(g, [[4.0, 9.0], [9.0, np.nan]])  # no value in cell (1, 1)
    half = Arithmetic(ArithmeticParams("/", right=2.0)).run(None, caps)
    out = Arithmetic(ArithmeticParams(">")).run(None, counts, half)
    assert (out.t.tolist(), out.value.tolist(), out.static) == ([1.0, 2.0], [1.0, 0.0], False)
    one_minus = Arithmetic(ArithmeticParams("-", left=1.0)).run(None, caps)
    assert one_minus.value.tolist() == [-3.0, -8.0, -8.0]


def test_arithmetic_rejects_two_numbers() -> None:
    """Arithmetic needs a matrix on one side."""
    with pytest.raises(ParamError, match="at least one operand"):
        ArithmeticParams("+", 1.0, 2.0)


def test_ttl_rates_retire_empty_cells() -> None:
    """Two empty observations retire a cell at ttl=2; a positive one keeps it for ever."""
    g = Grid((0.0, 0.0), 10.0, (1, 3))
    m = Matrix(g, [0, 0, 0, 0, 0], [0, 0, 1, 1, 1], [1.0, 2.0, 1.0, 2.0, 3.0], [0, 0, 0, 1, 0])
    out = TTLRates(TTLRatesParams(2)).run(None, m)
    assert out.to_dense().tolist() == [[0.0, 1.0, 1.0]]


def test_forecast_rates_outputs_variance_and_mean() -> None:
    """ForecastRates gives one rate and one prediction per observed cell, rates >= 0."""
    g = Grid((0.0, 0.0), 10.0, (1, 2))
    t = [0.0, HOUR, 2 * HOUR, 3 * HOUR]
    m = Matrix(g, [0] * 4, [0] * 4, t, [1.0, 3.0, 1.0, 3.0])
    foot = boxes_footprints("f", t, [(0, 0, 10, 10)] * 4)
    rates, preds = ForecastRates(ForecastRatesParams("simplegaussian")).run(
        _bctx(foot, (0, 0, 20, 10)), m
    )
    assert rates.cell_id.tolist() == preds.cell_id.tolist() == [0]
    assert rates.value[0] > 0 and rates.static and preds.static


def test_import_png_with_bounds(tmp_path: Path) -> None:
    """A PNG mask placed by explicit bounds lands on the right cells (north row first)."""
    img = np.zeros((2, 2), np.uint8)
    img[0, 1] = 255  # north-east quarter
    Image.fromarray(img).save(tmp_path / "mask.png")
    p = ImportParams(
        "mask.png", cell=10.0, xmin=0.0, ymin=0.0, xmax=20.0, ymax=20.0, base_dir=str(tmp_path)
    )
    out = Import(p).run(_bctx(boxes_footprints("f", [0.0], [(0, 0, 1, 1)]), (0.0, 0.0, 20.0, 20.0)))
    assert out.to_dense().tolist() == [[0.0, 0.0], [0.0, 1.0]]


def test_import_geojson_local(tmp_path: Path) -> None:
    """A GeoJSON polygon in region metres becomes a 0/1 mask by cell centres."""
    (tmp_path / "lot.geojson").write_text(
        '{"type": "Polygon", "coordinates": [[[0, 0], [10, 0], [10, 20], [0, 20], [0, 0]]]}'
    )
    p = ImportParams(str(tmp_path / "lot.geojson"), cell=10.0, crs="local")
    out = Import(p).run(_bctx(boxes_footprints("f", [0.0], [(0, 0, 1, 1)]), (0.0, 0.0, 20.0, 20.0)))
    assert out.to_dense().tolist() == [[1.0, 0.0], [1.0, 0.0]]


def _merge_inputs(between: list[tuple[float, ...]]) -> tuple[BatchContext, Sequences]:
    # s1 in flight a (t 0-10 s), s2 in flight b (t 1000-1010 s), both at (5, 5).
    da = _points("a", [0, 10], [0.0, 10.0], [5.0, 5.0], [5.0, 5.0])
    db = _points("b", [0, 10], [1000.0, 1010.0], [5.2, 5.2], [5.0, 5.0])
    d = Detections.concat([da, db])
    seqs = Sequences.from_lists([1, 2], [[0, 1], [2, 3]], d)
    fa = boxes_footprints("a", [0.0, 10.0], [(0, 0, 20, 20)] * 2)
    fb = boxes_footprints("b", [1000.0, 1010.0], [(0, 0, 20, 20)] * 2)
    parts = [fa, fb]
    if between:
        parts.append(boxes_footprints("c", [500.0] * len(between), between))
    return _bctx(Footprints.concat(parts), (0.0, 0.0, 20.0, 20.0)), seqs


def test_merge_joins_same_place_across_flights() -> None:
    """Two overlapping sequences with nothing seen in between merge under the first id."""
    bctx, seqs = _merge_inputs([])
    out = Merge(MergeParams()).update(bctx, None, seqs)
    assert out.id.tolist() == [1] and out.length.tolist() == [4]
    assert out.duration_s.tolist() == [1010.0]


def test_merge_refuses_when_the_place_was_seen_empty() -> None:
    """A frame in between that shows the place keeps the sequences apart."""
    bctx, seqs = _merge_inputs([(0, 0, 20, 20)])
    assert Merge(MergeParams()).update(bctx, None, seqs).id.tolist() == [1, 2]


def test_merge_ignores_a_frame_that_misses_the_place() -> None:
    """A frame in between that does not contain the box does not block the merge."""
    bctx, seqs = _merge_inputs([(10, 10, 20, 20)])
    assert Merge(MergeParams()).update(bctx, None, seqs).id.tolist() == [1]


class _Crops:
    def __init__(self, same: bool) -> None:
        rng = np.random.default_rng(3)
        self.a = (rng.random((32, 32)) * 255).astype(np.uint8)
        self.b = self.a if same else (rng.random((32, 32)) * 255).astype(np.uint8)

    def crop(self, flight_id: str, frame_idx: int, box_px: tuple[float, float, float, float]):  # type: ignore[no-untyped-def]
        return self.a if flight_id == "a" else self.b


@pytest.mark.parametrize(("same", "ids"), [(True, [1]), (False, [1, 2])])
def test_merge_needs_similar_crops(same: bool, ids: list[int]) -> None:
    """With crops, SSIM decides: identical crops merge, unrelated noise does not."""
    bctx, seqs = _merge_inputs([])
    d = seqs.detections
    px = Detections.from_columns(
        flight_id=d.flight_id, frame_idx=d.frame_idx, t=d.t, xmin_m=d.xmin_m, ymin_m=d.ymin_m,
        xmax_m=d.xmax_m, ymax_m=d.ymax_m, xyxy_px=np.tile([0.0, 0.0, 32.0, 32.0], (len(d), 1)),
    )  # fmt: skip
    seqs = Sequences(seqs.id, seqs.offsets, seqs.members, px)
    bctx = BatchContext(
        MemoryContext.from_tables(
            Detections.empty(), bctx.all_footprints(), bounds_m=bctx.bounds_m, crops=_Crops(same)
        ),
        bctx.flights, bctx.new_flights, bctx.now_t, bctx.start_t,
    )  # fmt: skip
    assert Merge(MergeParams()).update(bctx, None, seqs).id.tolist() == ids


def test_object_tracking_links_a_parked_car_per_flight() -> None:
    """SORT links a still car's boxes within each flight, never across flights."""
    d = Detections.concat([
        _points("a", [0, 1, 2, 3], [0.0, 1.0, 2.0, 3.0], [5.0] * 4, [5.0] * 4),
        _points("b", [0, 1, 2], [9.0, 10.0, 11.0], [5.0] * 3, [5.0] * 3),
    ])  # fmt: skip
    d = Detections(
        **{**{n: getattr(d, n) for n, _ in Detections._COLUMNS}, "id": np.arange(7) + 100}
    )
    out = ObjectTracking(ObjectTrackingParams()).run(None, d)
    assert out.id.tolist() == [100, 104] and out.length.tolist() == [4, 3]


def test_object_detection_groundtruth_noise_is_per_flight() -> None:
    """Ground-truth detections: misses drop rows, and a flight's noise is batch-independent."""
    truth = _points("a", list(range(200)), [float(k) for k in range(200)], [5.0] * 200, [5.0] * 200)
    truth = Detections.concat([truth, _points("b", [0], [500.0], [1.0], [1.0])])
    src = GroundTruthSource(truth, params=GroundTruthParams(jitter_m=0.5, miss_rate=0.25, seed=7))
    ctx = MemoryContext.from_tables(src, Footprints.empty(), bounds_m=(0.0, 0.0, 10.0, 10.0))
    bctx = BatchContext(ctx, ("a", "b"), ("a", "b"), 500.0, 0.0)
    op = ObjectDetection(ObjectDetectionParams("groundtruth"))
    both = op.run(bctx, VideoBatch(("a", "b")))
    only_a = op.run(bctx, VideoBatch(("a",)))
    assert 120 < (both.flight_id == "a").sum() < 180
    assert np.array_equal(both[both.flight_id == "a"].x_m, only_a.x_m)
    assert abs(float(np.std(only_a.x_m)) - 0.5) < 0.1


def test_groundtruth_reads_a_simulated_flight_dir(tmp_path: Path) -> None:
    """read_groundtruth turns objects.csv rows into boxes with times from poses.csv."""
    from skyquery.engine.ops.detection import read_groundtruth

    gt = tmp_path / "groundtruth"
    gt.mkdir()
    (tmp_path / "flight.json").write_text('{"id": "sim1"}')
    (gt / "poses.csv").write_text(
        "frame_idx,t,x_m,y_m,h_m,yaw_rad,pitch_rad,roll_rad\n0,100.0,0,0,50,0,0,0\n1,100.2,0,0,50,0,0,0\n"
    )
    (gt / "footprints.csv").write_text(
        "frame_idx,x0_m,y0_m,x1_m,y1_m,x2_m,y2_m,x3_m,y3_m\n0,0,0,10,0,10,10,0,10\n1,0,0,10,0,10,10,0,10\n"
    )
    (gt / "objects.csv").write_text(
        "frame_idx,object_id,cls,x_m,y_m,heading_rad,length_m,width_m,x0_px,y0_px,x1_px,y1_px\n"
        "1,7,car,5.0,5.0,1.5707963,4.0,2.0,1,2,3,4\n"
    )
    truth, foot = read_groundtruth(tmp_path)
    assert truth.t.tolist() == [100.2] and truth.extra["object_id"].tolist() == [7]
    assert np.allclose(
        [truth.xmin_m[0], truth.xmax_m[0], truth.ymin_m[0], truth.ymax_m[0]], [4, 6, 3, 7]
    )
    assert foot.t.tolist() == [100.0, 100.2] and shapely.area(foot.polygon[0]) == 100.0
