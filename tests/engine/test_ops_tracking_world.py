"""ObjectTracking in world metres: small boxes widened for matching, max_age for misses."""

from __future__ import annotations

import numpy as np
import pytest

from skyquery.engine.dataframes import Detections
from skyquery.engine.ops.tracking import ObjectTracking, ObjectTrackingParams, widen_boxes
from skyquery.engine.track import TrackParams
from skyquery.errors import ParamError


def _walk(frames: list[int], x: list[float], length_m: float, width_m: float) -> Detections:
    """One object in flight 'f' at y = 5, ids 100, 101, ..."""
    return Detections.from_columns(
        id=np.arange(len(frames)) + 100, flight_id="f", frame_idx=frames,
        t=[0.1 * k for k in frames], x_m=x, y_m=[5.0] * len(frames),
        length_m=length_m, width_m=width_m,
    )  # fmt: skip


def test_widen_boxes_grows_only_short_sides_about_the_centre() -> None:
    """A 0.5 x 0.3 box becomes 1.5 x 1.5 on its centre; a 4 x 2 box and a 4 x 1 box's
    long side are kept."""
    xyxy = np.array([[0.0, 0.0, 0.5, 0.3], [0.0, 0.0, 4.0, 2.0], [10.0, 0.0, 14.0, 1.0]])
    assert widen_boxes(xyxy, 1.5).tolist() == [
        [-0.5, -0.6, 1.0, 0.9], [0.0, 0.0, 4.0, 2.0], [10.0, -0.25, 14.0, 1.25],
    ]  # fmt: skip


def test_walking_pedestrian_is_one_sequence_only_with_widened_boxes() -> None:
    """0.5 x 0.3 m boxes 0.28 m apart have IoU 0.066 / 0.234 = 0.28 < 0.3: raw, every frame
    starts a track (the first three frames show as singletons); widened to 1.5 m, IoU is
    1.83 / 2.67 = 0.69 and the six detections are one sequence."""
    d = _walk(list(range(6)), [0.28 * k for k in range(6)], 0.5, 0.3)
    raw = ObjectTracking(ObjectTrackingParams(min_box_m=0.0)).run(None, d)
    assert raw.id.tolist() == [100, 101, 102] and raw.length.tolist() == [1, 1, 1]
    wide = ObjectTracking(ObjectTrackingParams()).run(None, d)
    assert wide.id.tolist() == [100] and wide.length.tolist() == [6]


def test_two_missed_frames_split_a_track_only_with_the_pixel_max_age() -> None:
    """A still car missed in frames 4 and 5: max_age=1 ends the track (the new one is shown
    from its third match, frame 9); the default max_age=3 keeps one track, reported again
    from its third match after the gap (frames 0-3 and 8-14)."""
    frames = [0, 1, 2, 3, *range(6, 15)]
    d = _walk(frames, [5.0] * len(frames), 4.5, 1.9)
    short = ObjectTracking(ObjectTrackingParams(max_age=1)).run(None, d)
    assert short.id.tolist() == [100, 107] and short.length.tolist() == [4, 6]
    assert d.frame_idx[short.members[short.offsets[1]]] == 9
    one = ObjectTracking(ObjectTrackingParams()).run(None, d)
    assert one.id.tolist() == [100] and one.length.tolist() == [11]


def test_pixel_tracker_keeps_the_published_defaults() -> None:
    """skyquery track's TrackParams stay max_age=1, min_hits=3, iou_threshold=0.3."""
    assert (TrackParams().max_age, TrackParams().min_hits, TrackParams().iou_threshold) == (
        1, 3, 0.3,
    )  # fmt: skip
    p = ObjectTrackingParams()
    assert (p.max_age, p.min_hits, p.iou_threshold, p.min_box_m) == (3, 3, 0.3, 1.5)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"min_box_m": -1.0}, "min_box_m must be a finite number >= 0"),
        ({"min_box_m": float("nan")}, "min_box_m must be a finite number >= 0"),
        ({"min_box_m": "big"}, "min_box_m must be a finite number >= 0"),
        ({"max_age": -1}, "max_age"),
    ],
)
def test_object_tracking_params_reject_bad_values(kwargs: dict[str, object], match: str) -> None:
    """Bad tracking parameters fail when built, naming the parameter."""
    with pytest.raises(ParamError, match=match):
        ObjectTrackingParams(**kwargs)  # type: ignore[arg-type]
