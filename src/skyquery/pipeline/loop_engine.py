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
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from skyquery.engine.context import AliasedDetections, DetectionSource, MemoryContext, StagedState
from skyquery.engine.dataframes import Frame
from skyquery.engine.execute import Executor
from skyquery.engine.ops.detection import GroundTruthParams, GroundTruthSource
from skyquery.engine.outputs import check_out_dir, output_files, write_outputs
from skyquery.engine.plan import PlanParams, plan_project
from skyquery.engine.project import Project
from skyquery.engine.runner import MODEL_HINT, Progress, RunParams, kinds, run_batches
from skyquery.errors import ParamError
from skyquery.geo.crs import Region
from skyquery.pipeline.context import BOUNDS_KEY
from skyquery.store.catalog import Catalog, check_store_path
from skyquery.store.state import StoreState


def run_flight_dirs(
    project: Project,
    store: Path,
    out: Path,
    dirs: Sequence[Path],
    region: Region,
    params: RunParams,
    groundtruth: GroundTruthParams,
    progress: Progress | None = None,
) -> tuple[dict[str, Frame], list[str]]:
    """Update ``project`` with the flights of ``dirs`` (every flight so far, in flight
    order) that its state in ``store`` has not seen; ``(every dataframe, the flights
    processed now)``.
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
        gt = GroundTruthSource.from_flight_dirs(list(dirs), groundtruth)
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
        todo = [f for f in flights if f not in ex.flights]
        frames = run_batches(ex, todo, progress)
        write_outputs(frames, out, region, params.formats, commit=state.commit)
        return frames, todo
