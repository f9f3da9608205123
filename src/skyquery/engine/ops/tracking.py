"""ObjectTracking (D → S): SORT over each flight's consecutive frames, in world metres."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from skyquery.engine.frames import Detections, Sequences
from skyquery.engine.registry import Operator, operator, param
from skyquery.engine.track import TrackParams, track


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
        """Track every flight in ``dets`` (new flights only: tracks never span flights)."""
        p = self.params
        tp = TrackParams(p.max_age, p.min_hits, p.iou_threshold)
        labels, index = [], []
        for fid in dict.fromkeys(dets.flight_id.tolist()):
            rows = np.flatnonzero(dets.flight_id == fid)
            f = dets.frame_idx[rows]
            xyxy = np.column_stack(
                [dets.xmin_m[rows], dets.ymin_m[rows], dets.xmax_m[rows], dets.ymax_m[rows]]
            )
            tr = track(f, xyxy, tp, first_frame=int(f.min()) if len(f) else 1)
            if len(tr) == 0:
                continue
            members = rows[tr.det]
            # A sequence's id is its first detection's id: stable across batches.
            order = np.lexsort((dets.t[members], tr.ids))
            ids_sorted, mem_sorted = tr.ids[order], members[order]
            first = np.unique(ids_sorted, return_index=True)[1]
            seq_id = dets.id[mem_sorted[first]]
            labels.append(np.repeat(seq_id, np.diff(np.append(first, len(ids_sorted)))))
            index.append(mem_sorted)
        if not labels:
            return Sequences.from_labels(np.zeros(0, np.int64), np.zeros(0, np.int64), dets)
        return Sequences.from_labels(np.concatenate(labels), np.concatenate(index), dets)
