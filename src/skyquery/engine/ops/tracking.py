"""ObjectTracking (D → S): SORT over each flight's consecutive frames, in world metres."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from skyquery.engine.frames import Detections, Sequences
from skyquery.engine.ops._common import flight_codes, group_starts
from skyquery.engine.ops._sort_batch import sort_flights
from skyquery.engine.registry import Operator, operator, param
from skyquery.engine.track import TrackParams


@dataclass(frozen=True)
class ObjectTrackingParams:
    """SORT's parameters, with the published defaults (see :class:`TrackParams`)."""

    max_age: Annotated[int, param("int", doc="frames a track may go unmatched before it ends")] = 1
    min_hits: Annotated[int, param("int", doc="matches before a track is reported")] = 3
    iou_threshold: Annotated[float, param("number", doc="least IoU of a match, in [0, 1]")] = 0.3

    def __post_init__(self) -> None:
        TrackParams(self.max_age, self.min_hits, self.iou_threshold)  # validates


@operator("ObjectTracking")
class ObjectTracking(Operator[ObjectTrackingParams]):
    """Link detections of one object across consecutive frames of a flight (SORT).

    Each flight is tracked on its own, frame by frame, on the world boxes. A sequence holds
    the detections that SORT reported for one track (the first ``min_hits - 1`` of a track
    are not reported, as in the published code), and its id is its first detection's id.

    Example: ``car_traj = ObjectTracking(cars)``.
    """

    inputs = (Detections,)
    output = Sequences
    params_type = ObjectTrackingParams
    mode = "append"

    def run(self, ctx: Any, dets: Detections) -> Sequences:
        """Track every flight in ``dets`` (new flights only: tracks never span flights).

        All flights step together (:func:`~skyquery.engine.ops._sort_batch.sort_flights`),
        which gives what SORT gives on each flight alone.
        """
        p = self.params
        tp = TrackParams(p.max_age, p.min_hits, p.iou_threshold)
        code, _ = flight_codes(dets.flight_id)
        xyxy = np.column_stack([dets.xmin_m, dets.ymin_m, dets.xmax_m, dets.ymax_m])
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
