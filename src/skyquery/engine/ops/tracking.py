"""ObjectTracking (D → S): SORT over each flight's consecutive frames, in world metres."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
import numpy.typing as npt

from skyquery.engine.dataframes import Detections, Sequences
from skyquery.engine.ops._common import flight_codes, group_starts
from skyquery.engine.registry import Operator, operator, param
from skyquery.engine.track import TrackParams
from skyquery.engine.track.batch import sort_flights
from skyquery.errors import ParamError


@dataclass(frozen=True)
class ObjectTrackingParams:
    """SORT's parameters for world-metre boxes from drone video.

    ``min_hits`` and ``iou_threshold`` are the published defaults (see
    :class:`TrackParams`, which ``skyquery track`` keeps for pixel boxes). Two settings
    differ from the published pixel tracker, because the engine tracks boxes in metres from
    5–10 fps drone video:

    * ``max_age`` is 3 (published: 1): with a few per cent of missed detections, two misses
      in a row are common over a minute-long stop, and each would end the track and start a
      second sequence for the same object; three frames are 0.3–0.6 s;
    * ``min_box_m`` (1.5 m): a box side shorter than this is widened about its centre to it
      before IoU association. A pedestrian's box (about 0.5 × 0.3 m) moves about its own
      size between frames at walking speed, so raw boxes barely overlap before the Kalman
      filter has a velocity; cars (4.5 × 1.9 m) are not changed. Only the association
      uses the widened boxes; the sequences hold the detections as they are. ``0`` turns
      it off.
    """

    max_age: Annotated[int, param("int", doc="frames a track may go unmatched before it ends")] = 3
    min_hits: Annotated[int, param("int", doc="matches before a track is reported")] = 3
    iou_threshold: Annotated[float, param("number", doc="least IoU of a match, in [0, 1]")] = 0.3
    min_box_m: Annotated[
        float, param("number", doc="box sides shorter than this (m) are widened for matching")
    ] = 1.5

    def __post_init__(self) -> None:
        TrackParams(self.max_age, self.min_hits, self.iou_threshold)  # validates
        m = self.min_box_m
        if isinstance(m, bool) or not isinstance(m, int | float) or not math.isfinite(m) or m < 0:
            raise ParamError(f"min_box_m must be a finite number >= 0 (metres), got {m!r}")


def widen_boxes(xyxy: npt.NDArray[np.float64], min_side_m: float) -> npt.NDArray[np.float64]:
    """``(n, 4)`` boxes with every side shorter than ``min_side_m`` widened about its centre.

    Examples
    --------
    >>> widen_boxes(np.array([[0.0, 0.0, 0.5, 0.3], [0.0, 0.0, 4.0, 2.0]]), 1.5).tolist()
    [[-0.5, -0.6, 1.0, 0.9], [0.0, 0.0, 4.0, 2.0]]
    """
    out = np.array(xyxy, dtype=np.float64, copy=True)
    for lo, hi in ((0, 2), (1, 3)):
        short = out[:, hi] - out[:, lo] < min_side_m
        mid = (out[short, lo] + out[short, hi]) / 2
        out[short, lo] = mid - min_side_m / 2
        out[short, hi] = mid + min_side_m / 2
    return out


@operator("ObjectTracking")
class ObjectTracking(Operator[ObjectTrackingParams]):
    """Link detections of one object across consecutive frames of a flight (SORT).

    Each flight is tracked on its own, frame by frame, on the world boxes (small boxes
    widened to ``min_box_m`` for matching). A sequence holds the detections that SORT
    reported for one track (the first ``min_hits - 1`` of a track are not reported, as in
    the published code), and its id is its first detection's id.

    Two defaults differ from the published pixel tracker (which ``skyquery track`` keeps):
    ``max_age`` is 3, not 1, so that two missed detections in a row (common over a minute
    at 5–10 fps with a few per cent of misses) do not split a track; and box sides shorter
    than ``min_box_m`` (1.5 m) are widened about their centre before IoU matching, so that
    a pedestrian's 0.5 × 0.3 m box, which moves about its own size between frames, still
    matches. Cars are not changed; the sequences hold the detections as they are.

    Example: ``car_traj = ObjectTracking(cars)``.
    """

    inputs = (Detections,)
    output = Sequences
    params_type = ObjectTrackingParams
    mode = "append"

    def run(self, ctx: Any, dets: Detections) -> Sequences:
        """Track every flight in ``dets`` (new flights only: tracks never span flights).

        All flights step together (:func:`~skyquery.engine.track.batch.sort_flights`),
        which gives what SORT gives on each flight alone.
        """
        p = self.params
        tp = TrackParams(p.max_age, p.min_hits, p.iou_threshold)
        code, _ = flight_codes(dets.flight_id)
        xyxy = np.column_stack([dets.xmin_m, dets.ymin_m, dets.xmax_m, dets.ymax_m])
        if p.min_box_m > 0:
            xyxy = widen_boxes(xyxy, float(p.min_box_m))
        members, track_id = sort_flights(code, dets.frame_idx, xyxy, tp)
        if len(members) == 0:
            return Sequences.from_labels(np.zeros(0, np.int64), np.zeros(0, np.int64), dets)
        # A sequence's id is its first detection's id: stable across batches.
        order = np.lexsort((dets.t[members], track_id))
        ids_sorted, mem_sorted = track_id[order], members[order]
        first = np.flatnonzero(group_starts(ids_sorted))
        seq_id = dets.id[mem_sorted[first]]
        labels = np.repeat(seq_id, np.diff(np.append(first, len(ids_sorted))))
        return Sequences.from_labels(labels, mem_sorted, dets)
