"""The engine's run context over the store: detections, footprints and state in DuckDB.

The engine never imports the store (DESIGN.md); this module joins them. It implements the
engine's protocols (:mod:`skyquery.engine.context`) over a :class:`~skyquery.store.Catalog`:

* :class:`StoreDetections` serves a registered model's rows of the ``detections`` table,
  and the built-in ``'groundtruth'`` source from a simulated flight's ``groundtruth/``
  folder (beside the ingested video), with the configured noise;
* :class:`StoreFootprints` serves the footprints of the ``frames`` table, or, for a flight
  without aligned frames, the simulator's ``groundtruth/footprints.csv``;
* :class:`skyquery.store.state.StoreState` keeps the operator state in ``engine_state``,
  behind a :class:`~skyquery.engine.context.StagedState`: nothing reaches the store until
  the run's outputs are written and ``ctx.state.commit()`` is called.

:func:`store_context` puts them together. The grid extent is fixed the first time a
project runs (saved in the state) so that matrices of later runs are on the same grid.
:func:`run_store` is ``skyquery run --store``: every stored flight not processed before is
one batch; the outputs and the new state are written together or not at all.
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import shapely

from skyquery.engine.context import AliasedDetections, DetectionSource, MemoryContext, StagedState
from skyquery.engine.dataframes import Detections, Footprints, Frame
from skyquery.engine.execute import Executor
from skyquery.engine.ops.detection import (
    GROUNDTRUTH,
    GroundTruthParams,
    GroundTruthSource,
    read_groundtruth,
)
from skyquery.engine.outputs import check_out_dir, output_files, write_outputs
from skyquery.engine.plan import PlanParams, SearchDir, plan_project
from skyquery.engine.project import Project
from skyquery.engine.runner import (
    MODEL_HINT,
    Progress,
    RunParams,
    check_grid_sizes,
    kinds,
    run_batches,
)
from skyquery.errors import NotFoundError, ParamError
from skyquery.flight.groundtruth import FOOTPRINTS_CSV, OBJECTS_CSV, groundtruth_dir
from skyquery.flight.io import LAYERS_DIR
from skyquery.geo.crs import Region
from skyquery.store.catalog import Catalog
from skyquery.store.queries import (
    DETECTION_COLUMNS,
    detection_models,
    frame_footprints,
    has_detections,
    model_detections,
)
from skyquery.store.state import StoreState

#: The state key under which the grid extent of a project is kept.
BOUNDS_KEY = "context/bounds_m"

#: How each column of the store's detections becomes a Detections column (else float).
_DET_KINDS: dict[str, type] = {"id": int, "frame_idx": int, "flight_id": str, "cls": str,
                               "model": str}  # fmt: skip


def flight_dir(catalog: Catalog, flight_id: str) -> Path | None:
    """The folder a flight was ingested from (its video's folder), or None."""
    rec = catalog.get_flight_record(flight_id)
    return Path(rec.media_path).parent if rec.media_path else None


def _groundtruth_dir(catalog: Catalog, flight_id: str) -> Path:
    d = flight_dir(catalog, flight_id)
    if d is None or not (groundtruth_dir(d) / OBJECTS_CSV).is_file():
        raise NotFoundError(
            f"expected a simulated flight with groundtruth/objects.csv for {flight_id!r}, "
            f"found none in {d}"
        )
    return d


def _column(tbl: pa.Table, name: str, dtype: type) -> np.ndarray:
    col = tbl.column(name)
    if dtype is float:
        return np.asarray(pc.fill_null(col.cast(pa.float64()), np.nan).to_numpy(), np.float64)
    if dtype is int:
        return np.asarray(col.to_numpy(), np.int64)
    return np.asarray(pc.fill_null(col, "").to_numpy(zero_copy_only=False), dtype=object)


@dataclass
class StoreDetections:
    """A :class:`~skyquery.engine.context.DetectionSource` over the store.

    Parameters
    ----------
    catalog : Catalog
    groundtruth : GroundTruthParams
        The noise of the ``'groundtruth'`` source.
    """

    catalog: Catalog
    groundtruth: GroundTruthParams = field(default_factory=GroundTruthParams)

    def models(self) -> Collection[str]:
        """``'groundtruth'``, every model with detections in the store, and every
        registered model (one that found nothing yet has no rows, but is a model)."""
        from skyquery.store.models import registered_models

        stored = [*detection_models(self.catalog), *registered_models(self.catalog)]
        return [GROUNDTRUTH, *dict.fromkeys(m for m in stored if m != GROUNDTRUTH)]

    def detections(self, model: str, flight_ids: Sequence[str]) -> Detections:
        """The detections of ``model`` in ``flight_ids``, flight by flight, by frame."""
        if model == GROUNDTRUTH and not has_detections(self.catalog, model):
            dirs = [_groundtruth_dir(self.catalog, f) for f in flight_ids]
            src = GroundTruthSource.from_flight_dirs(dirs, self.groundtruth)
            return src.detections(GROUNDTRUTH, list(flight_ids))
        if model not in self.models():
            raise NotFoundError(
                f"expected detections of model {model!r} in store {self.catalog.path}, "
                f"found models {list(self.models())}"
            )
        parts = []
        for f in flight_ids:
            tbl = model_detections(self.catalog, model, f)
            cols_np: dict[str, Any] = {
                c: _column(tbl, c, _DET_KINDS.get(c, float)) for c in DETECTION_COLUMNS
            }
            parts.append(Detections(**cols_np))
        return Detections.concat(parts)


@dataclass
class StoreFootprints:
    """A :class:`~skyquery.engine.context.FootprintIndex` over the store's ``frames`` table,
    falling back to a simulated flight's ``groundtruth/footprints.csv``."""

    catalog: Catalog
    _cache: dict[str, Footprints] = field(default_factory=dict, init=False, repr=False)

    def footprints(self, flight_ids: Sequence[str]) -> Footprints:
        """The frames of ``flight_ids`` in that order, each by frame index."""
        return Footprints.concat([self._flight(f) for f in flight_ids])

    def _flight(self, flight_id: str) -> Footprints:
        if flight_id in self._cache:
            return self._cache[flight_id]
        tbl = frame_footprints(self.catalog, flight_id)
        if tbl.num_rows:
            foot = Footprints.from_arrow(tbl)
        else:
            d = flight_dir(self.catalog, flight_id)
            if d is None or not (groundtruth_dir(d) / FOOTPRINTS_CSV).is_file():
                raise NotFoundError(
                    f"expected frames with footprints for flight {flight_id!r} in store "
                    f"{self.catalog.path} or groundtruth/footprints.csv in {d}, found neither"
                )
            _, foot = read_groundtruth(d)
        self._cache[flight_id] = foot
        return foot


def store_context(
    catalog: Catalog,
    *,
    bounds_m: tuple[float, float, float, float] | None = None,
    groundtruth: GroundTruthParams | None = None,
    base_dir: str | Path = ".",
) -> MemoryContext:
    """A run context over the store's flights.

    Parameters
    ----------
    catalog
        An open, writable catalog (the state is written to it).
    bounds_m
        The grid extent. When None, the extent saved by an earlier run is used, else the
        bounds of every stored flight's footprints (then saved).
    groundtruth
        Noise of the ``'groundtruth'`` source.
    base_dir
        Where relative Import paths are looked up when the program gives no folder.
    """
    state = StagedState(StoreState(catalog))
    foot = StoreFootprints(catalog)
    flights = [r.id for r in catalog.list_flights()]
    saved = state.get(BOUNDS_KEY)
    if bounds_m is None and saved is not None:
        bounds_m = tuple(json.loads(saved))
    if bounds_m is None:
        if not flights:
            raise ParamError(
                f"expected flights in store {catalog.path} to size the grid, found none"
            )
        bb = shapely.bounds(foot.footprints(flights).polygon)
        if len(bb) == 0:
            raise ParamError(f"expected frame footprints in store {catalog.path}, found none")
        bounds_m = (float(bb[:, 0].min()), float(bb[:, 1].min()),
                    float(bb[:, 2].max()), float(bb[:, 3].max()))  # fmt: skip
    state.put(BOUNDS_KEY, json.dumps(list(bounds_m)).encode())
    if flights:
        region = catalog.get_region(catalog.get_flight_record(flights[0]).region)
    else:
        regions = catalog.list_regions()
        region = regions[0] if regions else Region("local", 0.0, 0.0)
    ctx = MemoryContext.from_tables(
        StoreDetections(catalog, groundtruth or GroundTruthParams()),
        Footprints.empty(),
        bounds_m=bounds_m,
        region=region,
        state=state,
        base_dir=base_dir,
    )
    ctx.footprints = foot
    return ctx


def layer_dirs(catalog: Catalog, flight_ids: Sequence[str]) -> list[SearchDir]:
    """The ``layers/`` folder of each flight's directory that has one, in flight order."""
    out = []
    for f in flight_ids:
        d = flight_dir(catalog, f)
        if d is not None and (d / LAYERS_DIR).is_dir():
            out.append(SearchDir(d / LAYERS_DIR, f"the layers of flight {f} ({d / LAYERS_DIR})"))
    return out


def store_search_dirs(catalog: Catalog, region: Region, dest: Path) -> list[SearchDir]:
    """Where a stored project's Import files are looked up after the program's folder:
    each flight's ``layers/``, then the store's layers of ``region`` (exported to ``dest``)."""
    flights = [r.id for r in catalog.list_flights()]
    return [*layer_dirs(catalog, flights), *_region_layers(catalog, region, dest)]


def _region_layers(catalog: Catalog, region: Region, dest: Path) -> list[SearchDir]:
    """The store's layers of ``region`` exported into ``dest`` (none when the store has no
    layer support)."""
    try:
        from skyquery.store.layers import export_region_layers  # type: ignore[import-not-found,unused-ignore]
    except ImportError:  # pragma: no cover - the store's layers module is optional
        return []
    if not export_region_layers(catalog, region.name, dest):
        return []
    return [SearchDir(dest, f"the store's layers of region {region.name!r}")]


def run_store(
    project: Project,
    store: Path,
    out: Path,
    params: RunParams,
    groundtruth: GroundTruthParams,
    progress: Progress | None = None,
    *,
    only: Collection[str] | None = None,
) -> tuple[dict[str, Frame], int, int]:
    """``skyquery run --store``: the stored flights not processed before, one batch each.

    The outputs go to ``out`` and the operator state to the store together: a failure
    at any point leaves both as they were, so a rerun processes the same flights.
    ``only`` restricts the new batches to these flights (``skyquery process``: the
    flights whose every stage is done), in the store's order.

    Returns
    -------
    (frames, new, total)
        Every named dataframe, the flights processed now, and all processed so far.
    """
    if store.is_dir():
        raise ParamError(f"expected --store to name a store file, got the folder {store}")
    if not store.is_file():
        raise ParamError(f"expected a store at {store}, found no such file")
    with Catalog.open(store) as cat, tempfile.TemporaryDirectory(prefix="skyquery-layers-") as tmp:
        ctx = store_context(cat, bounds_m=params.bounds_m, groundtruth=groundtruth)
        source: DetectionSource = ctx.detections
        if params.models:
            source = AliasedDetections(source, params.models)
            ctx.detections = source
        flights = [r.id for r in cat.list_flights()]
        regions = {f: cat.get_flight_record(f).region for f in flights}
        if len(set(regions.values())) > 1:
            a, b = list(dict.fromkeys(regions.values()))[:2]
            raise ParamError(
                f"expected the flights of store {store} to be of one region, got {a!r} and "
                f"{b!r}; run each region on its own (--bounds and state are per region)"
            )
        dirs = store_search_dirs(cat, ctx.region, Path(tmp))
        plan = plan_project(
            project,
            PlanParams(default_cell_m=params.cell_m),
            models=source.models(),
            check_files=True,
            search_dirs=dirs,
            model_hint=MODEL_HINT,
        )
        check_out_dir(out, output_files(kinds(plan), params.formats))
        check_grid_sizes(plan, ctx.bounds_m, params.max_cells)
        ex = Executor(plan, ctx, persist=True)
        todo = [f for f in flights if f not in ex.flights and (only is None or f in only)]
        frames = run_batches(ex, todo, progress)
        staged = ctx.state
        commit = staged.commit if isinstance(staged, StagedState) else None
        write_outputs(frames, out, ctx.region, params.formats, commit=commit)
        return frames, len(todo), len(ex.flights)
