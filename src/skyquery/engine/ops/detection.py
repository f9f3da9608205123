"""ObjectDetection (V → D) and the built-in ``groundtruth`` detection source.

``ObjectDetection(Video, 'car_model')`` pulls the detections of a registered model from the
run context, already in world coordinates. The ``groundtruth`` source turns a simulator's true
objects (``groundtruth/objects.csv`` of a flight directory) into detections with configurable
noise (position jitter, misses, false positives), so that the engine's accuracy can be
measured apart from the detector's. The noise of a flight depends only on the seed and the
flight id, so a flight gives the same detections in whatever batch it arrives.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import shapely

from skyquery.engine.context import VideoBatch
from skyquery.engine.dataframes import Detections, Footprints
from skyquery.engine.registry import Operator, Video, operator, param
from skyquery.errors import FlightFormatError, NotFoundError, ParamError
from skyquery.flight.groundtruth import groundtruth_dir, read_footprints, read_objects, read_poses
from skyquery.flight.io import FLIGHT_JSON, read_flight_meta
from skyquery.geo.crs import Region

#: The name of the built-in ground-truth detection source.
GROUNDTRUTH = "groundtruth"


@dataclass(frozen=True)
class ObjectDetectionParams:
    """Which detections to read.

    Parameters
    ----------
    model : str
        A registered detection model's name, or ``'groundtruth'``.
    cls : str
        Keep only this class (``'car'``, ``'pedestrian'``); ``''`` keeps every class.
    """

    model: Annotated[str, param("model", doc="a registered detection model, or 'groundtruth'")]
    cls: Annotated[str, param("string", doc="keep only this object class ('' keeps all)")] = ""

    def __post_init__(self) -> None:
        if not isinstance(self.model, str) or not self.model:
            raise ParamError(f"model must be a non-empty string, got {self.model!r}")
        if not isinstance(self.cls, str):
            raise ParamError(f"cls must be a string, got {self.cls!r}")


@operator("ObjectDetection")
class ObjectDetection(Operator[ObjectDetectionParams]):
    """The detections of a registered model in the new flights, in world metres.

    Example: ``cars = ObjectDetection(Video, 'car_model')``.
    """

    inputs = (Video,)
    output = Detections
    params_type = ObjectDetectionParams
    mode = "append"

    def run(self, ctx: Any, video: VideoBatch) -> Detections:
        """Read this batch's detections from ``ctx.detections``."""
        d = ctx.detections.detections(self.params.model, list(video.flight_ids))
        if self.params.cls:
            d = d[d.cls == self.params.cls]
        return d


def detection_ids(flight_id: str, n: int) -> np.ndarray:
    """Ids unique across flights and stable whatever batch a flight is in: crc32 · 2³¹ + row."""
    return np.int64(zlib.crc32(flight_id.encode()) & 0x7FFFFFFF) * np.int64(2**31) + np.arange(
        n, dtype=np.int64
    )


@dataclass(frozen=True)
class GroundTruthParams:
    """Noise added to true objects to make ``groundtruth`` detections.

    Parameters
    ----------
    jitter_m : float
        Standard deviation of Gaussian noise on the box centre, metres.
    miss_rate : float
        Probability in ``[0, 1)`` that a true object is not detected in a frame.
    false_positives_per_frame : float
        Mean (Poisson) number of spurious car-sized boxes per frame, placed uniformly in the
        frame's footprint bounding box.
    seed : int
        Seed of the noise (mixed with the flight id).
    """

    jitter_m: float = 0.0
    miss_rate: float = 0.0
    false_positives_per_frame: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.jitter_m) and self.jitter_m >= 0):
            raise ParamError(f"jitter_m must be a finite number >= 0, got {self.jitter_m!r}")
        if not 0.0 <= self.miss_rate < 1.0:
            raise ParamError(f"miss_rate must be in [0, 1), got {self.miss_rate!r}")
        fp = self.false_positives_per_frame
        if not (math.isfinite(fp) and fp >= 0):
            raise ParamError(f"false_positives_per_frame must be finite and >= 0, got {fp!r}")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**63):
            raise ParamError(f"expected a seed in [0, 2**63), got {self.seed!r}")


@dataclass
class GroundTruthSource:
    """A detection source serving ``'groundtruth'`` from true objects, with noise.

    Parameters
    ----------
    truth : Detections
        The true objects as noise-free detections (``extra['object_id']`` keeps their ids).
    footprints : Footprints
        Frames of the same flights (false positives are placed in them).
    params : GroundTruthParams
    regions : dict
        The region of each flight (from its flight.json), by flight id.
    """

    truth: Detections
    footprints: Footprints = field(default_factory=Footprints.empty)
    params: GroundTruthParams = field(default_factory=GroundTruthParams)
    regions: dict[str, Region] = field(default_factory=dict)

    def models(self) -> Collection[str]:
        """Only ``'groundtruth'``."""
        return [GROUNDTRUTH]

    def detections(self, model: str, flight_ids: Sequence[str]) -> Detections:
        """Noisy detections of the true objects of ``flight_ids``, flight by flight."""
        if model != GROUNDTRUTH:
            raise NotFoundError(f"expected model {GROUNDTRUTH!r} from this source, got {model!r}")
        return Detections.concat([self._flight(f) for f in flight_ids])

    def _flight(self, flight_id: str) -> Detections:
        p = self.params
        d = self.truth[self.truth.flight_id == flight_id]
        rng = np.random.default_rng([p.seed, zlib.crc32(flight_id.encode())])
        keep = rng.random(len(d)) >= p.miss_rate
        dx, dy = rng.normal(0.0, p.jitter_m, (2, len(d))) if p.jitter_m > 0 else (0.0, 0.0)
        d = Detections(
            **{
                **{n: getattr(d, n) for n, _ in Detections._COLUMNS},
                "xmin_m": d.xmin_m + dx, "xmax_m": d.xmax_m + dx,
                "ymin_m": d.ymin_m + dy, "ymax_m": d.ymax_m + dy,
                "model": np.full(len(d), GROUNDTRUTH, object),
            },
            extra=dict(d.extra),
        )[keep]  # fmt: skip
        parts = [d]
        foot = self.footprints[self.footprints.flight_id == flight_id]
        if p.false_positives_per_frame > 0 and len(foot):
            k = rng.poisson(p.false_positives_per_frame, len(foot))
            rows = np.repeat(np.arange(len(foot)), k)
            b = shapely.bounds(foot.polygon[rows])
            x = b[:, 0] + rng.random(len(rows)) * (b[:, 2] - b[:, 0])
            y = b[:, 1] + rng.random(len(rows)) * (b[:, 3] - b[:, 1])
            fp = Detections.from_columns(
                flight_id=flight_id, frame_idx=foot.frame_idx[rows], t=foot.t[rows],
                x_m=x, y_m=y, length_m=4.5, width_m=1.9, heading_rad=rng.random(len(rows)) * 3,
                cls_="car", score=0.5, model=GROUNDTRUTH,
                extra={k2: np.full(len(rows), -1, dtype=v.dtype) for k2, v in d.extra.items()},
            )  # fmt: skip
            parts.append(fp)
        out = Detections.concat(parts)
        order = np.lexsort((out.xmin_m, out.frame_idx))
        out = out[order]
        return Detections(
            **{**{n: getattr(out, n) for n, _ in Detections._COLUMNS},
               "id": detection_ids(flight_id, len(out))},
            extra=dict(out.extra),
        )  # fmt: skip

    @classmethod
    def from_flight_dirs(
        cls, dirs: Sequence[str | Path], params: GroundTruthParams | None = None
    ) -> GroundTruthSource:
        """Read ``groundtruth/`` of simulated flight directories."""
        truths, foots, regions = [], [], {}
        for d in map(Path, dirs):
            truth, foot = read_groundtruth(d)
            truths.append(truth)
            foots.append(foot)
            region = flight_region(d)
            if region is not None and len(foot):
                regions[str(foot.flight_id[0])] = region
        return cls(
            Detections.concat(truths),
            Footprints.concat(foots),
            params or GroundTruthParams(),
            regions,
        )


def flight_region(flight_dir: str | Path) -> Region | None:
    """The region of a flight directory's ``flight.json`` (None when it names none)."""
    d = read_flight_meta(flight_dir)
    if "region" not in d:
        return None
    try:
        return Region.from_dict(d["region"])
    except (AttributeError, KeyError, TypeError, ValueError) as e:
        raise FlightFormatError(
            f"expected a region with name, lon and lat in {Path(flight_dir) / FLIGHT_JSON}, "
            f"got {d['region']!r} ({e})"
        ) from None


def read_groundtruth(flight_dir: str | Path) -> tuple[Detections, Footprints]:
    """The true objects and the frames' footprints of one simulated flight directory.

    Reads ``flight.json`` (the id) and, with :mod:`skyquery.flight.groundtruth`,
    ``groundtruth/poses.csv`` (frame times), ``footprints.csv`` and ``objects.csv``.
    """
    meta = read_flight_meta(flight_dir)
    if "id" not in meta:
        raise FlightFormatError(
            f"expected an id in {Path(flight_dir) / FLIGHT_JSON}, got the keys {sorted(meta)}"
        )
    flight_id = str(meta["id"])
    gt = groundtruth_dir(flight_dir)
    poses, corners, objs = read_poses(gt), read_footprints(gt), read_objects(gt)
    t_of = dict(zip(poses.frame_idx.tolist(), poses.t.tolist(), strict=True))
    fidx = corners.frame_idx
    foot = Footprints.from_corners(flight_id, fidx, [t_of[int(f)] for f in fidx], corners.corners_m)
    of = objs.frame_idx
    truth = Detections.from_columns(
        flight_id=flight_id,
        frame_idx=of,
        t=np.asarray([t_of[int(f)] for f in of], dtype=np.float64),
        x_m=objs.x_m, y_m=objs.y_m, length_m=objs.length_m, width_m=objs.width_m,
        heading_rad=objs.heading_rad,
        cls_=objs.cls,
        xyxy_px=objs.box_px,
        model=GROUNDTRUTH,
        extra={"object_id": objs.object_id},
    )  # fmt: skip
    return truth, foot
