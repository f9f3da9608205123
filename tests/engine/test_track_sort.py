"""SORT on tiny hand-made sequences, with hand-computed answers."""

from __future__ import annotations

import numpy as np
import pytest

from skyquery.engine.track import SortTracker, TrackParams, associate, iou_matrix, track
from skyquery.errors import ParamError


def _box(x1: float, y1: float, w: float, h: float) -> list[float]:
    return [x1, y1, x1 + w, y1 + h]


def _rows(res, f: int) -> tuple[list[int], np.ndarray]:  # type: ignore[no-untyped-def]
    sel = res.frame == f
    return res.ids[sel].tolist(), res.xyxy[sel]


def test_iou_matrix_hand_values() -> None:
    """IoU of two 10x10 squares offset by 5 px is 50/150; disjoint boxes give 0."""
    a = np.array([_box(0, 0, 10, 10)])
    b = np.array([_box(5, 0, 10, 10), _box(20, 20, 5, 5), _box(0, 0, 10, 10)])
    np.testing.assert_allclose(iou_matrix(a, b), [[1 / 3, 0.0, 1.0]])


def test_associate_uses_the_optimal_assignment_not_greedy() -> None:
    """Hungarian picks 0.4 + 0.45 over the greedy 0.5 pair, as SORT's linear_assignment."""
    iou = np.array([[0.5, 0.4], [0.45, 0.0]])
    det, trk, new = associate(iou, 0.3)
    assert det.tolist() == [0, 1]
    assert trk.tolist() == [1, 0]
    assert new.tolist() == []


def test_associate_orders_new_detections_as_published() -> None:
    """Never-assigned detections come first, then those of pairs undone for low IoU."""
    # Det 1 overlaps both tracks, so the Hungarian path runs. Its best total (1.0) pairs
    # det 0 -> trk 1 (0.1, undone) and det 1 -> trk 0 (0.9), and leaves det 2 unassigned.
    iou = np.array([[0.0, 0.1], [0.9, 0.8], [0.15, 0.0]])
    det, trk, new = associate(iou, 0.3)
    assert (det.tolist(), trk.tolist()) == ([1], [0])
    assert new.tolist() == [2, 0]


def test_two_boxes_at_constant_velocity_keep_their_ids() -> None:
    """Two boxes moving 1 px/frame keep ids 1 and 2; frame 2's box is the Kalman update."""
    frames, boxes = [], []
    for f in range(1, 11):
        frames += [f, f]
        boxes += [_box(f - 1, 0, 10, 20), _box(100, 50 + f - 1, 20, 10)]
    res = track(np.array(frames), np.array(boxes))
    for f in range(1, 11):
        ids, xyxy = _rows(res, f)
        assert ids == [2, 1]  # descending id, as the published code writes them
    # Frame 2: prior centre = frame 1's, P = P0 + Q after predict, so the gain on the
    # centre is (10 + 10000 + 1) / (10 + 10000 + 1 + 1) = 10011 / 10012.
    _, xyxy = _rows(res, 2)
    gain = 10011 / 10012
    np.testing.assert_allclose(xyxy[1], [gain, 0, 10 + gain, 20], rtol=0, atol=1e-9)
    np.testing.assert_allclose(xyxy[0], [100, 50 + gain, 120, 60 + gain], rtol=0, atol=1e-9)
    # Once the velocity is learned the filtered boxes follow the detections closely.
    _, xyxy = _rows(res, 10)
    np.testing.assert_allclose(xyxy, [_box(100, 59, 20, 10), _box(9, 0, 10, 20)], atol=0.05)
    # Every detection belongs to the track of its box.
    assert res.det_track_id.tolist() == [1, 2] * 10


def test_a_box_gone_longer_than_max_age_gets_a_new_id() -> None:
    """max_age=1: a 1-frame gap keeps id 1; a 2-frame gap starts id 2."""
    still = _box(0, 0, 10, 10)
    one_gap = [1, 2, 3, 4, 5, 7, 8, 9, 10]
    res = track(np.array(one_gap), np.array([still] * len(one_gap)))
    assert set(res.ids.tolist()) == {1}
    # The streak restarts after the gap, so the track hides for frames 7 and 8.
    assert res.frame.tolist() == [1, 2, 3, 4, 5, 9, 10]
    two_gap = [1, 2, 3, 4, 5, 8, 9, 10, 11]
    res = track(np.array(two_gap), np.array([still] * len(two_gap)))
    assert res.det_track_id.tolist() == [1] * 5 + [2] * 4
    assert res.frame.tolist() == [1, 2, 3, 4, 5, 11]


def test_max_age_three_bridges_a_three_frame_gap() -> None:
    """max_age=3 keeps the id over a 3-frame gap that max_age=1 would break."""
    fr = [1, 2, 3, 4, 5, 9, 10]
    res = track(np.array(fr), np.array([_box(0, 0, 10, 10)] * len(fr)), TrackParams(max_age=3))
    assert res.det_track_id.tolist() == [1] * 7


def test_min_hits_shows_new_tracks_only_in_the_first_frames() -> None:
    """In frames 1..3 a new track shows at once; one born at frame 5 shows from frame 8."""
    frames, boxes = [], []
    for f in range(1, 11):
        frames.append(f)
        boxes.append(_box(0, 0, 10, 10))
        if f >= 5:
            frames.append(f)
            boxes.append(_box(50, 50, 10, 10))
    res = track(np.array(frames), np.array(boxes))
    assert res.frame[res.ids == 1].tolist() == list(range(1, 11))
    assert res.frame[res.ids == 2].tolist() == [8, 9, 10]
    res = track(np.array(frames), np.array(boxes), TrackParams(min_hits=1))
    assert res.frame[res.ids == 2].tolist() == [6, 7, 8, 9, 10]


@pytest.mark.parametrize(
    ("dx", "same_track"),
    [
        (5.38, True),  # IoU = 4.62 / 15.38 = 0.3004 > 0.3
        (5.39, False),  # IoU = 4.61 / 15.39 = 0.2995 < 0.3
    ],
)
def test_iou_threshold_boundary(dx: float, same_track: bool) -> None:
    """A 10x10 box that jumps dx px matches its track iff the IoU is above 0.3."""
    boxes = np.array([_box(0, 0, 10, 10), _box(dx, 0, 10, 10)])
    res = track(np.array([1, 2]), boxes)
    assert res.det_track_id.tolist() == ([1, 1] if same_track else [1, 2])


def test_empty_frames_still_count() -> None:
    """Frames without detections are tracker steps: a box seen at frame 4 only is not shown."""
    res = track(np.array([4]), np.array([_box(0, 0, 10, 10)]))
    assert len(res) == 0
    assert res.det_track_id.tolist() == [1]
    res = track(np.array([4]), np.array([_box(0, 0, 10, 10)]), first_frame=4)
    assert res.frame.tolist() == [4]


def test_tracker_step_is_the_same_as_track() -> None:
    """Stepping a SortTracker frame by frame gives the rows of track()."""
    rng = np.random.default_rng(3)
    frames = np.repeat(np.arange(1, 21), 3)
    base = np.array([_box(0, 0, 20, 40), _box(60, 0, 20, 40), _box(0, 80, 30, 30)])
    boxes = (
        np.tile(base, (20, 1))
        + rng.normal(0, 1.0, (60, 1))
        + np.repeat(np.arange(20), 3)[:, None] * np.array([2.0, 0.0, 2.0, 0.0])
    )
    res = track(frames, boxes)
    trk = SortTracker()
    ids = []
    for f in range(1, 21):
        ids += trk.step(boxes[frames == f]).ids.tolist()
    assert ids == res.ids.tolist()
    assert sorted(set(ids)) == [1, 2, 3]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"max_age": -1}, "max_age must be an integer >= 0, got -1"),
        ({"min_hits": 2.5}, "min_hits must be an integer >= 0, got 2.5"),
        ({"iou_threshold": 1.5}, r"iou_threshold must be a number in \[0, 1\], got 1.5"),
        ({"iou_threshold": True}, r"iou_threshold must be a number in \[0, 1\], got True"),
    ],
)
def test_track_params_are_checked(kwargs: dict[str, object], match: str) -> None:
    """Bad SORT parameters fail at construction with the value in the message."""
    with pytest.raises(ParamError, match=match):
        TrackParams(**kwargs)  # type: ignore[arg-type]


def test_track_rejects_mismatched_columns() -> None:
    """One box per frame number is required."""
    with pytest.raises(ParamError, match="got 1 boxes and 2 frames"):
        track(np.array([1, 2]), np.array([_box(0, 0, 1, 1)]))
