"""The loop's engine update with video off: the program over flight directories, its
state in the store.

With no video there is nothing to ingest (the store's ``flights`` hold videos) and nothing
to align; each landed flight directory still holds its telemetry and the simulator's
truth (:mod:`skyquery.pipeline.loop_truth`). :func:`run_flight_dirs` runs the program's
incremental update over the flights not processed before, with the ``'groundtruth'``
source (true objects with noise) and the true footprints, exactly as
:func:`skyquery.pipeline.context.run_store` does over stored flights: the operator state
lives in the store's ``engine_state``, and the outputs and the new state are written
together or not at all, so a run killed at any point and run again processes the same
flights once.

Only the flights the state has not seen are read in full (their true objects); of the
others the engine needs only the frames' footprints (``ToMatrix``, ``Merge`` and
``Priority`` read every flight's), which a :class:`FootprintCache` keeps in memory from
round to round, so a round's cost does not grow with the flights flown before it.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skyquery.engine.context import AliasedDetections, DetectionSource, MemoryContext, StagedState
from skyquery.engine.dataframes import Detections, Footprints, Frame
from skyquery.engine.execute import Executor
from skyquery.engine.ops.detection import (
    GroundTruthParams,
    GroundTruthSource,
    flight_region,
    read_groundtruth,
)
from skyquery.engine.outputs import check_out_dir, output_files, write_outputs
from skyquery.engine.plan import PlanParams, plan_project
from skyquery.engine.project import Project
from skyquery.engine.runner import MODEL_HINT, Progress, RunParams, kinds, run_batches
from skyquery.errors import ParamError
from skyquery.geo.crs import Region
from skyquery.pipeline.context import BOUNDS_KEY
from skyquery.store.catalog import Catalog, check_store_path
from skyquery.store.state import StoreState


@dataclass
class FootprintCache:
    """Each flight directory's frame footprints and region, read once."""

    _flights: dict[Path, tuple[Footprints, Region | None]] = field(default_factory=dict)

    def get(self, flight_dir: Path) -> tuple[Footprints, Region | None]:
        """The footprints and region of ``flight_dir`` (read on first use)."""
        key = Path(flight_dir).resolve()
        if key not in self._flights:
            _, foot = read_groundtruth(key)
            self._flights[key] = (foot, flight_region(key))
        return self._flights[key]

    def put(self, flight_dir: Path, foot: Footprints, region: Region | None) -> None:
        """Remember what a full read of ``flight_dir`` gave."""
        self._flights[Path(flight_dir).resolve()] = (foot, region)


def groundtruth_source(
    new: Sequence[Path],
    seen: Sequence[Path],
    params: GroundTruthParams,
    cache: FootprintCache,
) -> GroundTruthSource:
    """The ``'groundtruth'`` source over ``new`` (true objects and footprints) and ``seen``
    (footprints only: flights whose detections the engine's state already holds)."""
    truths: list[Detections] = []
    foots: list[Footprints] = []
    regions: dict[str, Region] = {}
    for d in new:
        truth, foot = read_groundtruth(d)
        cache.put(d, foot, flight_region(d))
        truths.append(truth)
    for d in [*seen, *new]:
        foot, region = cache.get(d)
        foots.append(foot)
        if region is not None and len(foot):
            regions[str(foot.flight_id[0])] = region
    return GroundTruthSource(Detections.concat(truths), Footprints.concat(foots), params, regions)


def run_flight_dirs(
    project: Project,
    store: Path,
    out: Path,
    dirs: Sequence[Path],
    region: Region,
    params: RunParams,
    groundtruth: GroundTruthParams,
    progress: Progress | None = None,
    *,
    seen: Sequence[Path] = (),
    cache: FootprintCache | None = None,
) -> tuple[dict[str, Frame], list[str]]:
    """Update ``project`` with the flights of ``dirs`` that its state in ``store`` has not
    seen; ``(every dataframe, the flights processed now)``.

    ``seen`` are the flights flown before, whose detections the state holds (only their
    footprints are read, through ``cache``); a flight of ``dirs`` that the state has seen
    already (a kill after the engine's commit) is skipped.
    """
    if params.bounds_m is None:
        raise ParamError("expected the grid's bounds for a run over flight directories, got none")
    check_store_path(store)
    with Catalog.open(store) as cat, tempfile.TemporaryDirectory(prefix="skyquery-loop-"):
        state = StagedState(StoreState(cat))
        saved = state.get(BOUNDS_KEY)
        if saved is not None and tuple(json.loads(saved)) != tuple(params.bounds_m):
            raise ParamError(
                f"expected the grid of store {store} ({json.loads(saved)}), got bounds "
                f"{list(params.bounds_m)}"
            )
        state.put(BOUNDS_KEY, json.dumps(list(params.bounds_m)).encode())
        cache = cache if cache is not None else FootprintCache()
        gt = groundtruth_source(list(dirs), list(seen), groundtruth, cache)
        source: DetectionSource = gt
        if params.models:
            source = AliasedDetections(gt, params.models)
        ctx = MemoryContext.from_tables(source, gt.footprints, bounds_m=params.bounds_m,
                                        region=region, state=state)  # fmt: skip
        plan = plan_project(project, PlanParams(default_cell_m=params.cell_m),
                            models=source.models(), check_files=True, search_dirs=[],
                            model_hint=MODEL_HINT)  # fmt: skip
        check_out_dir(out, output_files(kinds(plan), params.formats))
        ex = Executor(plan, ctx, persist=True)
        foot = gt.footprints
        order = np.argsort(foot.t, kind="stable")
        flights = list(dict.fromkeys(foot.flight_id[order].tolist()))
        new = set(gt.truth.flight_id.tolist()) | {
            str(f.flight_id[0]) for f in (cache.get(d)[0] for d in dirs) if len(f)
        }
        lost = [f for f in flights if f not in new and f not in ex.flights]
        if lost:
            raise ParamError(
                f"expected the engine state in {store} to hold flight {lost[0]} (processed "
                "before), got no trace of it; resume the loop with the store it started with"
            )
        todo = [f for f in flights if f in new and f not in ex.flights]
        frames = run_batches(ex, todo, progress)
        write_outputs(frames, out, region, params.formats, commit=state.commit)
        return frames, todo
