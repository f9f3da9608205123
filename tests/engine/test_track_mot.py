"""MOTChallenge files: reading, writing, sequence names and the errors on bad rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skyquery.engine.track import format_mot_tracks, parse_mot, read_mot, sequence_name
from skyquery.errors import TrackFormatError


def test_read_detections_converts_xywh_to_xyxy(test_data: Path) -> None:
    """The two-box file reads as 12 rows; xyxy adds the size to the corner."""
    m = read_mot(test_data / "mot_two_boxes_det.txt")
    assert len(m) == 12
    assert m.frame[:4].tolist() == [1, 1, 2, 2]
    assert m.ids.tolist() == [-1] * 12
    np.testing.assert_allclose(m.xyxy[:2], [[0, 0, 10, 20], [100, 50, 120, 60]])
    np.testing.assert_allclose(m.score[:2], [0.95, 0.90])


def test_track_rows_round_trip() -> None:
    """Rows written in SORT's format read back with their frame, id and 2-decimal box."""
    frame = np.array([1, 1, 2])
    ids = np.array([2, 1, 1])
    xyxy = np.array([[0.004, 1.0, 10.5, 21.0], [5.0, 6.0, 7.125, 8.0], [-3.333, 0, 1, 1]])
    text = format_mot_tracks(frame, ids, xyxy)
    assert text.splitlines()[1] == "1,1,5.00,6.00,2.12,2.00,1,-1,-1,-1"
    back = parse_mot(text)
    assert back.frame.tolist() == [1, 1, 2]
    assert back.ids.tolist() == [2, 1, 1]
    np.testing.assert_allclose(back.xyxy, xyxy, atol=0.01)


@pytest.mark.parametrize(
    ("name", "match"),
    [
        ("mot_short_row.txt", r"mot_short_row.txt:2: expected at least 6 .* got 5"),
        (
            "mot_not_a_number.txt",
            r"mot_not_a_number.txt:3: expected a number in field 4, got 'abc'",
        ),
        ("mot_fractional_frame.txt", r"mot_fractional_frame.txt:1: .*whole frame .*'1.5'"),
        ("mot_zero_width.txt", r"mot_zero_width.txt:2: .*positive width and height.*0,0,0,10"),
        ("mot_missing.txt", r"expected a MOTChallenge file, found nothing at .*mot_missing.txt"),
    ],
)
def test_bad_files_name_the_file_and_line(test_data: Path, name: str, match: str) -> None:
    """Each malformed file raises one TrackFormatError naming the file and the line."""
    with pytest.raises(TrackFormatError, match=match):
        read_mot(test_data / name)


@pytest.mark.parametrize(
    ("path", "name"),
    [
        ("MOT15/train/TUD-Campus/det/det.txt", "TUD-Campus"),
        ("mot15/det/TUD-Campus/det.txt", "TUD-Campus"),
        ("KITTI-17/dets.txt", "KITTI-17"),
        ("det.txt", "det"),
    ],
)
def test_sequence_name(path: str, name: str) -> None:
    """The sequence is the folder above det/, else the file's folder, else its stem."""
    assert sequence_name(path) == name
