"""Every operator and every writer takes empty input: the paper's programs on no detections
and on one detection, and each writer on empty frames."""

from __future__ import annotations

import csv
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _flight_dirs import LAYERS, write_layer

from skyquery.engine.context import AliasedDetections, MemoryContext
from skyquery.engine.dataframes import Detections, Footprints, Frame, Matrix, Sequences
from skyquery.engine.execute import Executor
from skyquery.engine.ops.detection import GroundTruthSource
from skyquery.engine.outputs import OUTPUT_FORMATS, write_frame, write_outputs
from skyquery.engine.plan import Plan, SearchDir, plan_project
from skyquery.engine.project import load_project
from skyquery.engine.runner import run_batches
from skyquery.geo.crs import Region
from skyquery.geo.grid import Grid

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "programs"
#: The paper's programs as two projects (scheduling.sky builds on parking.sky's names).
PROJECTS = {
    "paper": ("parking", "pedestrians", "hazards"),
    "scheduling": ("parking", "scheduling"),
}
ALIASES = {"car_model": "groundtruth", "ped_model": "groundtruth"}
REGION = Region("lot", 8.68, 50.11)
T0 = 1700000000.0
BOUNDS = (0.0, 0.0, 40.0, 40.0)
SETTINGS = settings(
    max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@pytest.fixture(scope="module")
def layers(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A layers/ folder with the Import files the programs name."""
    d = tmp_path_factory.mktemp("layers")
    for name, mask in LAYERS.items():
        write_layer(d, name, mask)
    return d


def _plans(layers: Path) -> dict[str, Plan]:
    return {
        k: plan_project(
            load_project([EXAMPLES / f"{n}.sky" for n in names]),
            models=["groundtruth", *ALIASES],
            check_files=True,
            search_dirs=[SearchDir(layers, "layers")],
        )
        for k, names in PROJECTS.items()
    }


def _footprints(n_frames: int) -> Footprints:
    """``n_frames`` frames of flight f1 at 1 fps, each seeing the whole 40 m square."""
    corners = np.tile([[0.0, 0.0], [40.0, 0.0], [40.0, 40.0], [0.0, 40.0]], (n_frames, 1, 1))
    return Footprints.from_corners("f1", np.arange(n_frames), T0 + np.arange(n_frames), corners)


def _run(plan: Plan, truth: Detections, foot: Footprints) -> dict[str, Frame]:
    source = AliasedDetections(GroundTruthSource(truth, foot), ALIASES)
    ctx = MemoryContext.from_tables(source, foot, bounds_m=BOUNDS, region=REGION)
    flights = list(dict.fromkeys(foot.flight_id.tolist()))
    return run_batches(Executor(plan, ctx, persist=False), flights)


def _check_written(frames: dict[str, Frame]) -> None:
    """Written in every format, each file holds exactly the frame's rows, in lon/lat."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        write_outputs(frames, out, REGION, OUTPUT_FORMATS)
        for name, f in frames.items():
            assert pq.read_table(out / f"{name}.parquet").num_rows == len(f), name
            feats = json.loads((out / f"{name}.geojson").read_text())["features"]
            assert len(feats) == len(f), name
            for feat in feats:
                xy = np.asarray(feat["geometry"]["coordinates"], dtype=float).reshape(-1, 2)
                assert np.all(np.abs(xy - [8.68, 50.11]) < 0.01), name
            with open(out / f"{name}.csv", newline="") as fh:
                assert len(list(csv.reader(fh))) == len(f) + 1, name


def _check_types(plan: Plan, frames: dict[str, Frame]) -> None:
    for name, ref in plan.names.items():
        assert type(frames[name]) is plan.type_of(ref).kind, name


@SETTINGS
@given(n_frames=st.sampled_from([0, 1, 3]))
def test_paper_programs_on_no_detections(layers: Path, n_frames: int) -> None:
    """No detections: every Detections and Sequences output is empty; a ToMatrix output has
    a 0 per observed cell (64 cells of 5 m, 1 of 64 m), none without frames; all written."""
    for plan in _plans(layers).values():
        frames = _run(plan, Detections.empty(), _footprints(n_frames))
        _check_types(plan, frames)
        for name, f in frames.items():
            if isinstance(f, Detections | Sequences):
                assert len(f) == 0, name
        observed = 64 if n_frames else 0
        for name in ("new", "roads"):
            if name in frames:
                m = frames[name]
                assert isinstance(m, Matrix) and len(m) == observed, name
                assert np.all(m.value == 0), name
        if "raw" in frames:
            assert len(frames["raw"]) == (1 if n_frames else 0)
            assert np.all(frames["raw"].value == 0)  # type: ignore[union-attr]
        _check_written(frames)


@SETTINGS
@given(
    frame=st.integers(0, 2),
    x_m=st.floats(-10.0, 50.0, allow_subnormal=False),
    y_m=st.floats(-10.0, 50.0, allow_subnormal=False),
    cls=st.sampled_from(["car", "pedestrian"]),
)
def test_paper_programs_on_one_detection(
    layers: Path, frame: int, x_m: float, y_m: float, cls: str
) -> None:
    """One detection: cars and ped hold it; nothing lasts 120 s, 5 s or 4 detections, so
    parked, good, ped_road and hazards are empty; CountNew of no tracks is 0 in all 64
    observed cells; at most one track of one detection."""
    truth = Detections.from_columns(
        flight_id=["f1"], frame_idx=[frame], t=[T0 + frame], x_m=[x_m], y_m=[y_m],
        length_m=1.0, width_m=1.0, cls_=cls, model="groundtruth",
        extra={"object_id": np.array([7])},
    )  # fmt: skip
    plans = _plans(layers)
    paper = _run(plans["paper"], truth, _footprints(3))
    _check_types(plans["paper"], paper)
    assert len(paper["cars"]) == 1 and len(paper["ped"]) == 1
    assert np.allclose(paper["cars"].x_m, [x_m], atol=1e-9)  # type: ignore[union-attr]
    for name in ("parked", "good", "ped_road", "hazards"):
        assert len(paper[name]) == 0, name
    tracks = paper["car_traj"]
    assert isinstance(tracks, Sequences) and len(tracks) <= 1
    assert tracks.length.tolist() in ([], [1])
    new = paper["new"]
    assert isinstance(new, Matrix) and len(new) == 64 and np.all(new.value == 0)
    _check_written(paper)
    sched = _run(plans["scheduling"], truth, _footprints(3))
    _check_types(plans["scheduling"], sched)
    assert len(sched["parked"]) == 0 and np.all(sched["total"].value == 0)  # type: ignore[union-attr]
    _check_written(sched)


GRID = Grid((0.0, 0.0), 5.0, (2, 3))
EMPTY: dict[str, Frame] = {
    "detections": Detections.empty(),
    "sequences": Sequences.empty(),
    "matrix": Matrix.empty(GRID),
    "static": Matrix.empty(GRID, static=True),
}


@pytest.mark.parametrize("kind", sorted(EMPTY))
@pytest.mark.parametrize("fmt", OUTPUT_FORMATS)
def test_each_writer_takes_an_empty_frame(tmp_path: Path, kind: str, fmt: str) -> None:
    """An empty frame writes a valid empty file: 0 Parquet rows, 0 features, a header."""
    write_frame(EMPTY[kind], "x", fmt, tmp_path, REGION)
    if fmt == "parquet":
        assert pq.read_table(tmp_path / "x.parquet").num_rows == 0
        if kind == "sequences":
            assert pq.read_table(tmp_path / "x.detections.parquet").num_rows == 0
    elif fmt == "geojson":
        gj = json.loads((tmp_path / "x.geojson").read_text())
        assert gj == {"type": "FeatureCollection", "features": []}
    else:
        lines = (tmp_path / "x.csv").read_text().splitlines()
        assert len(lines) == 1 and lines[0].startswith("i,j" if "matrix" in kind or kind ==
                                                       "static" else "id,")  # fmt: skip


def test_empty_footprints_round_trip(tmp_path: Path) -> None:
    """Footprints with no frames write and read back as 0 frames."""
    pq.write_table(Footprints.empty().to_arrow(), tmp_path / "f.parquet")
    assert len(Footprints.from_arrow(pq.read_table(tmp_path / "f.parquet"))) == 0


def test_empty_sequences_geojson_used_to_crash() -> None:
    """Sequences.to_geojson of no sequences is an empty collection (was an IndexError)."""
    assert Sequences.empty().path() == []
    assert Sequences.empty().to_geojson(REGION)["features"] == []
