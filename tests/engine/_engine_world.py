"""Tiny hand-made worlds for the engine tests (imported by the test modules)."""

from __future__ import annotations

import numpy as np
import shapely

from skyquery.engine.context import MemoryContext
from skyquery.engine.dataframes import Detections, Footprints
from skyquery.engine.ops.detection import detection_ids

HOUR = 3600.0


def boxes_footprints(flight: str, t: list[float], boxes: list[tuple[float, ...]]) -> Footprints:
    """Footprints of frames 0..n-1 of ``flight``: one axis-aligned box each."""
    polys = np.asarray([shapely.box(*b) for b in boxes], dtype=object)
    return Footprints(np.full(len(t), flight, object), np.arange(len(t)), np.asarray(t), polys)


def parking_world(n_flights: int = 3, n_frames: int = 60) -> MemoryContext:
    """Flights an hour apart over a 40 m square, 1 fps: a car parked at (15, 15) in every
    flight, and a car driving east at 1 m/s along y = 30 in every flight."""
    dets, foots = [], []
    for k in range(n_flights):
        fid = f"f{k}"
        t = k * HOUR + np.arange(n_frames, dtype=np.float64)
        foots.append(boxes_footprints(fid, t.tolist(), [(0.0, 0.0, 40.0, 40.0)] * n_frames))
        f = np.arange(n_frames)
        x = np.concatenate([np.full(n_frames, 15.0), 2.0 + f * 0.5])
        y = np.concatenate([np.full(n_frames, 15.0), np.full(n_frames, 30.0)])
        ff = np.concatenate([f, f])
        order = np.argsort(ff, kind="stable")
        d = Detections.from_columns(
            id=detection_ids(fid, 2 * n_frames),
            flight_id=fid, frame_idx=ff[order], t=np.concatenate([t, t])[order],
            x_m=x[order], y_m=y[order], length_m=4.5, width_m=2.0, model="groundtruth",
        )  # fmt: skip
        dets.append(d)
    return MemoryContext.from_tables(
        Detections.concat(dets), Footprints.concat(foots), bounds_m=(0.0, 0.0, 40.0, 40.0)
    )


def rows(frame: object) -> list[dict[str, object]]:
    """A frame's rows as dicts, NaN replaced by None so that equal rows compare equal."""
    out = []
    for r in frame.to_arrow().to_pylist():  # type: ignore[attr-defined]
        out.append({k: (None if isinstance(v, float) and v != v else v) for k, v in r.items()})
    return out
