"""The typed frames table: from an aligner's frames, validation, and the frames.csv writer."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from skyquery.align.frames_table import CSV_HEADER, FramesTable
from skyquery.align.types import FramePose, pose_homography
from skyquery.errors import ParamError
from skyquery.geo.camera import Intrinsics, Pose

INTR = Intrinsics.from_fov(64, 36, 60.0)


def _frames() -> list[FramePose]:
    pose = Pose(10.0, 20.0, 60.0, 0.5)
    return [
        FramePose(0, 1.0, pose, pose_homography(INTR, pose), 0.9, "ok", "fast", 40),
        FramePose(1, 1.5, None, pose_homography(INTR, None), 0.0, "no telemetry", "fast"),
    ]


def test_from_frames_keeps_poses_and_marks_frames_without_one() -> None:
    """Pose columns, H and footprint per frame; a frame without a pose is NaN and None."""
    tbl = FramesTable.from_frames(_frames(), INTR)
    assert len(tbl) == 2 and tbl.frame_idx.dtype == np.int64
    assert tbl.x_m is not None and tbl.x_m[0] == 10.0 and np.isnan(tbl.x_m[1])
    assert tbl.H_img_to_world is not None and tbl.H_img_to_world.shape == (2, 3, 3)
    assert np.isnan(tbl.H_img_to_world[1]).all()
    assert tbl.footprint is not None and tbl.footprint[1] is None
    assert tbl.footprint[0].contains(tbl.footprint[0].centroid)
    assert tbl.method is not None and list(tbl.method) == ["fast", "fast"]


def test_from_no_frames_is_an_empty_table() -> None:
    tbl = FramesTable.from_frames([], INTR)
    assert len(tbl) == 0 and tbl.H_img_to_world is not None
    assert tbl.H_img_to_world.shape == (0, 3, 3)


def test_a_flat_H_is_reshaped_and_a_bad_one_refused() -> None:
    tbl = FramesTable(frame_idx=[3], t=[0.0], H_img_to_world=np.eye(3).reshape(1, 9))
    assert tbl.H_img_to_world is not None and tbl.H_img_to_world.shape == (1, 3, 3)
    with pytest.raises(ParamError, match=r"'H_img_to_world' of shape \(N, 3, 3\)"):
        FramesTable(frame_idx=[3], t=[0.0], H_img_to_world=np.zeros(5))


def test_write_csv_is_the_one_layout(tmp_path: Path) -> None:
    """Header, one row per frame, footprint WKT ('' for none), H row-major."""
    dest = tmp_path / "out" / "frames.csv"
    FramesTable.from_frames(_frames(), INTR).write_csv(dest)
    with open(dest, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == CSV_HEADER
    assert rows[1][:2] == ["0", "1.000000"] and rows[1][-1].startswith("POLYGON")
    assert rows[2][-1] == "" and rows[2][2] == "nan" and rows[2][-3] == "no telemetry"
    assert [p.name for p in dest.parent.iterdir()] == ["frames.csv"]


def test_write_csv_of_some_columns_leaves_the_others_empty(tmp_path: Path) -> None:
    dest = tmp_path / "frames.csv"
    FramesTable(frame_idx=[7], t=[2.0], h_m=[50.0]).write_csv(dest)
    row = dest.read_text(encoding="utf-8").splitlines()[1].split(",")
    assert row[:5] == ["7", "2.000000", "nan", "nan", "50.0000"]
    assert row[-3:] == ["", "", ""]


def test_a_failed_write_leaves_no_file(tmp_path: Path) -> None:
    """Written under a temporary name: an error mid-file leaves neither file behind."""
    bad = FramesTable(frame_idx=[0], t=[0.0], footprint=np.array([object()], dtype=object))
    with pytest.raises(TypeError):
        bad.write_csv(tmp_path / "frames.csv")
    assert list(tmp_path.iterdir()) == []
