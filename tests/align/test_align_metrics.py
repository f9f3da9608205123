"""The alignment error against the simulator's true poses: reader and summary."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skyquery.align.metrics import read_true_poses, truth_error
from skyquery.align.types import FramePose
from skyquery.errors import ParamError
from skyquery.geo.camera import Camera, Intrinsics, Pose

INTR = Intrinsics.from_fov(640, 360, 63.0)


def _frame(k: int, H: np.ndarray) -> FramePose:
    """A frame ``k`` whose homography is ``H``."""
    return FramePose(k, float(k), None, H, 1.0, "ok", "test")


def test_truth_error_of_shifted_poses_by_hand() -> None:
    """Poses 1 m and 3 m off the truth: per-frame 1 and 3 m; no truth or no H: left out."""
    truth = {k: Pose(10.0 * k, 0.0, 60.0, 0.0) for k in range(3)}
    frames = [
        _frame(0, Camera(INTR, Pose(1.0, 0.0, 60.0, 0.0)).H_img_to_world()),  # 1 m east
        _frame(1, Camera(INTR, Pose(10.0, 3.0, 60.0, 0.0)).H_img_to_world()),  # 3 m north
        _frame(2, np.full((3, 3), np.nan)),  # not aligned
        _frame(7, np.eye(3)),  # no true pose
    ]
    e = truth_error(INTR, frames, truth)
    assert e.per_frame_m[:2] == pytest.approx([1.0, 3.0])
    assert np.isnan(e.per_frame_m[2:]).all()
    assert (e.n_frames, e.median_m, e.p90_m) == (2, pytest.approx(2.0), pytest.approx(2.8))
    assert str(e) == "error vs true poses: median 2.00 m, p90 2.80 m (2 frames)"


def test_read_true_poses_reads_the_simulators_csv(tmp_path: Path) -> None:
    """Two rows of poses.csv come back as frame index -> Pose, column by column."""
    (tmp_path / "poses.csv").write_text(
        "frame_idx,t,x_m,y_m,h_m,yaw_rad,pitch_rad,roll_rad\n"
        "0,100.0,1.5,-2.0,60.0,0.5,0.0,0.0\n"
        "1,100.2,2.5,-2.0,61.0,0.6,0.01,-0.02\n"
    )
    got = read_true_poses(tmp_path)
    assert got == {
        0: Pose(1.5, -2.0, 60.0, 0.5, 0.0, 0.0),
        1: Pose(2.5, -2.0, 61.0, 0.6, 0.01, -0.02),
    }


def test_read_true_poses_missing_file_and_column(tmp_path: Path) -> None:
    """No poses.csv, or one without yaw_rad: one ParamError naming the file."""
    with pytest.raises(ParamError, match=r"^expected the simulator's true poses at .*poses.csv"):
        read_true_poses(tmp_path)
    (tmp_path / "poses.csv").write_text("frame_idx,t,x_m,y_m,h_m\n0,0,0,0,60\n")
    with pytest.raises(ParamError, match=r"missing \['yaw_rad', 'pitch_rad', 'roll_rad'\]$"):
        read_true_poses(tmp_path)
