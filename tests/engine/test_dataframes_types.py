"""Detections, Sequences and Matrix: selection, concat, Arrow round trips, exports."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _engine_world import rows

from skyquery.engine.dataframes import Detections, Matrix, Sequences, dump_frame, load_frame
from skyquery.errors import ParamError
from skyquery.geo.crs import Region
from skyquery.geo.grid import Grid


def _dets() -> Detections:
    return Detections.from_columns(
        flight_id=["a", "a", "b"], frame_idx=[0, 1, 0], t=[0.0, 1.0, 5.0],
        x_m=[0.0, 3.0, 10.0], y_m=[0.0, 4.0, 10.0], length_m=4.0, width_m=2.0,
        heading_rad=[0.0, np.pi / 2, 0.0], model="m", extra={"object_id": [7, 7, 8]},
    )  # fmt: skip


def test_rotated_box_becomes_axis_aligned_bounds() -> None:
    """A 4 x 2 m box turned 90 degrees spans 2 m east-west and 4 m north-south."""
    d = _dets()
    assert (d.xmax_m - d.xmin_m).tolist() == pytest.approx([4.0, 2.0, 4.0])
    assert (d.ymax_m - d.ymin_m).tolist() == pytest.approx([2.0, 4.0, 2.0])


def test_detections_select_concat_and_arrow() -> None:
    """Masks select rows (extra too), concat appends, Arrow round-trips every column."""
    d = _dets()
    sub = d[d.flight_id == "a"]
    assert len(sub) == 2 and sub.extra["object_id"].tolist() == [7, 7]
    both = Detections.concat([sub, d[np.array([2])]])
    assert both.t.tolist() == [0.0, 1.0, 5.0]
    back = Detections.from_arrow(d.to_arrow())
    assert back.flight_id.tolist() == ["a", "a", "b"] and back.extra["object_id"].tolist() == [
        7,
        7,
        8,
    ]
    assert len(Detections.empty()) == 0


def test_detections_bad_mask_is_rejected() -> None:
    """A mask of the wrong length is a ParamError naming both lengths."""
    with pytest.raises(ParamError, match=r"shape \(3,\)"):
        _dets()[np.array([True, False])]


def test_sequences_derived_columns_and_selection() -> None:
    """Length, displacement and duration per sequence; selection keeps its detections."""
    s = Sequences.from_lists([5, 6], [[1, 0], [2]], _dets())
    assert s.length.tolist() == [2, 1]
    assert s.displacement_m.tolist() == [5.0, 0.0]
    assert s.start_t.tolist() == [0.0, 5.0] and s.duration_s.tolist() == [1.0, 0.0]
    one = s[np.array([False, True])]
    assert one.id.tolist() == [6] and len(one.detections) == 1
    cat = Sequences.concat([s, one])
    assert cat.id.tolist() == [5, 6, 6] and cat.length.tolist() == [2, 1, 1]


def test_sequences_offsets_are_checked() -> None:
    """Offsets that do not cover the members are rejected."""
    with pytest.raises(ParamError, match="offsets must start at 0"):
        Sequences(np.array([1]), np.array([0, 3]), np.array([0, 1]), _dets())


def test_matrix_static_dense_round_trip() -> None:
    """A dense static matrix has a row per cell and comes back from to_dense."""
    g = Grid((0.0, 0.0), 10.0, (2, 3))
    v = np.arange(6.0).reshape(2, 3)
    m = Matrix.from_dense(g, v)
    assert m.static and len(m) == 6 and np.array_equal(m.to_dense(), v)
    back = Matrix.from_arrow(m.to_arrow())
    assert back.grid == g and back.static and np.array_equal(back.value, m.value)


def test_matrix_static_rows_have_no_time() -> None:
    """A static matrix refuses rows with times."""
    with pytest.raises(ParamError, match="static Matrix has t = NaN"):
        Matrix(Grid((0.0, 0.0), 1.0, (1, 1)), [0], [0], [3.0], [1.0], static=True)


@pytest.mark.parametrize("kind", ["detections", "sequences", "matrix"])
def test_state_bytes_round_trip(kind: str) -> None:
    """Every frame type survives the state store's byte form."""
    d = _dets()
    f = {
        "detections": d,
        "sequences": Sequences.from_lists([5, 6], [[0, 1], [2]], d),
        "matrix": Matrix(Grid((0.0, 0.0), 1.0, (2, 2)), [0, 1], [1, 1], [3.0, 4.0], [1.0, 0.0]),
    }[kind]
    back = load_frame(dump_frame(f))
    assert type(back) is type(f) and rows(back) == rows(f)


def test_geojson_and_csv_exports(tmp_path: Path) -> None:
    """GeoJSON is WGS84 with the columns as properties; CSV has one line per row."""
    region = Region("r", 8.0, 50.0)
    s = Sequences.from_lists([5], [[0, 1]], _dets())
    gj = s.to_geojson(region)
    feat = gj["features"][0]
    assert feat["geometry"]["type"] == "LineString" and feat["properties"]["id"] == 5
    lon, lat = feat["geometry"]["coordinates"][0]
    assert abs(lon - 8.0) < 1e-6 and abs(lat - 50.0) < 1e-6
    m = Matrix.from_dense(Grid((0.0, 0.0), 10.0, (1, 1)), [[2.0]])
    assert json.loads(json.dumps(m.to_geojson(region)))["features"][0]["properties"]["t"] is None
    s.to_csv(tmp_path / "s.csv")
    lines = (tmp_path / "s.csv").read_text().splitlines()
    assert lines[0].startswith("id,flight_id,cls,start_t") and len(lines) == 2
