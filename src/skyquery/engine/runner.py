"""What ``skyquery run`` does: read its inputs, check them, run a project, write the outputs.

The inputs are in-memory tables: detections from a Parquet file (``--detections``, with the
frames' footprints from ``--footprints``: the engine's columns or an exported frames
GeoParquet) or from simulated flight directories (``--groundtruth``). The store path
(``--store``) lives in :mod:`skyquery.pipeline.context` and shares the checks here.

Every check on the user's input runs before any flight is processed and before anything is
written: input paths, the output folder (:func:`~skyquery.engine.outputs.check_out_dir`),
the flights' region, and the size of every matrix grid (:func:`check_grid_sizes`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import shapely

from skyquery.engine.context import (
    AliasedDetections,
    DetectionSource,
    MemoryContext,
    MemoryDetections,
)
from skyquery.engine.dataframes import Detections, Footprints, Frame, Matrix
from skyquery.engine.execute import Executor
from skyquery.engine.ops.detection import GroundTruthParams, GroundTruthSource
from skyquery.engine.ops.import_ import kind_of
from skyquery.engine.outputs import DEFAULT_FORMATS, check_out_dir, output_files, write_outputs
from skyquery.engine.plan import Plan, PlanParams, SearchDir, plan_project
from skyquery.engine.project import Project
from skyquery.errors import ParamError
from skyquery.flight.io import LAYERS_DIR
from skyquery.geo.crs import Region
from skyquery.geo.grid import Grid

#: The most cells a matrix grid may have (``run`` refuses more before allocating any).
MAX_GRID_CELLS = 10**7

#: The hint of an unregistered-model error in ``run`` and ``check``.
MODEL_HINT = "use --model {model}=groundtruth to run it on a simulated flight's ground truth"

#: Called after each flight with (flights done, flights in all).
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class RunParams:
    """How ``skyquery run`` runs a project.

    Parameters
    ----------
    cell_m : float
        The default grid cell, metres.
    bounds_m : (xmin, ymin, xmax, ymax) or None
        The grid extent; None takes the footprints' bounds.
    formats : tuple of str
        Output formats (:data:`~skyquery.engine.outputs.OUTPUT_FORMATS`).
    models : dict
        Model aliases: a program's model name -> a model the source has
        (``{"car_model": "groundtruth"}``).
    anchor_lonlat : (lon, lat) or None
        The region anchor; None takes the flights' region.
    max_cells : int
        The largest matrix grid allowed.
    """

    cell_m: float = 5.0
    bounds_m: tuple[float, float, float, float] | None = None
    formats: tuple[str, ...] = DEFAULT_FORMATS
    models: Mapping[str, str] = field(default_factory=dict)
    anchor_lonlat: tuple[float, float] | None = None
    max_cells: int = MAX_GRID_CELLS

    def __post_init__(self) -> None:
        PlanParams(default_cell_m=self.cell_m)  # the same check as the planner's
        if self.bounds_m is not None:
            b = tuple(float(v) for v in self.bounds_m)
            if (
                len(b) != 4
                or not all(math.isfinite(v) for v in b)
                or not (b[2] > b[0] and b[3] > b[1])
            ):
                raise ParamError(
                    f"expected --bounds xmin,ymin,xmax,ymax with xmax > xmin and ymax > ymin, "
                    f"got {self.bounds_m}"
                )
        if not self.formats:
            raise ParamError("expected at least one output format, got none")


@dataclass(frozen=True)
class RunInputs:
    """What a run reads: detections, footprints, the flights' region and layer folders."""

    source: DetectionSource
    footprints: Footprints
    region: Region | None
    layer_dirs: tuple[SearchDir, ...] = ()


# ------------------------------------------------------------------- input checks


def input_file(path: Path, option: str) -> Path:
    """``path`` when it is an existing file, else a ParamError naming ``option``."""
    if path.is_dir():
        raise ParamError(f"expected {option} to name a file, got the folder {path}")
    if not path.is_file():
        raise ParamError(f"expected {option} to name an existing file, got {path} (no such file)")
    return path


def input_dir(path: Path, option: str) -> Path:
    """``path`` when it is an existing folder, else a ParamError naming ``option``."""
    if path.is_file():
        raise ParamError(f"expected {option} to name a folder, got the file {path}")
    if not path.is_dir():
        raise ParamError(
            f"expected {option} to name an existing folder, got {path} (no such folder)"
        )
    return path


def _read_table(path: Path, option: str) -> pa.Table:
    input_file(path, option)
    try:
        return pq.read_table(path)
    except (OSError, ValueError, pa.ArrowException) as e:
        raise ParamError(f"expected {option} {path} to be a Parquet file, got: {e}") from e


def read_footprints(path: Path, region: Region | None) -> Footprints:
    """The frames of a Parquet file: the engine's columns (``footprint_wkb`` in region
    metres) or a frames GeoParquet from ``skyquery export`` (a lon/lat ``geometry``,
    turned into the metres of ``region``); frames without a footprint are left out."""
    table = _read_table(path, "--footprints")
    cols = set(table.column_names)
    need = {"flight_id", "frame_idx", "t"}
    if not need <= cols or not ({"footprint_wkb", "geometry"} & cols):
        raise ParamError(
            f"expected --footprints {path} to have columns flight_id, frame_idx, t and "
            f"footprint_wkb (or an exported 'geometry'), got {sorted(cols)}"
        )
    if "footprint_wkb" in cols:
        table = table.filter(table.column("footprint_wkb").is_valid())
        return Footprints.from_arrow(table)
    if region is None:
        raise ParamError(
            f"expected --anchor LON,LAT (the region the detections' metres are in) to read "
            f"the lon/lat footprints of {path}, got none"
        )
    table = table.filter(table.column("geometry").is_valid())
    geoms = shapely.from_wkb(np.asarray(table.column("geometry").to_pylist(), dtype=object))

    def to_local(xy: np.ndarray) -> np.ndarray:
        x, y = region.to_local(xy[:, 0], xy[:, 1])
        return np.column_stack([x, y])

    local = shapely.transform(geoms, to_local)
    wkb = pa.array(list(shapely.to_wkb(local)), type=pa.binary())
    return Footprints.from_arrow(table.append_column("footprint_wkb", wkb))


def one_region(regions: Mapping[str, Region]) -> Region | None:
    """The one region of these flights (None for none); flights of two regions are refused."""
    distinct = list(dict.fromkeys(regions.values()))
    if len(distinct) > 1:
        a, b = distinct[:2]
        fa = next(f for f, r in regions.items() if r == a)
        fb = next(f for f, r in regions.items() if r == b)
        raise ParamError(
            f"expected flights of one region, got {a.name!r} ({fa}) and {b.name!r} ({fb}); "
            "run each region on its own"
        )
    return distinct[0] if distinct else None


def memory_inputs(
    *,
    detections: Path | None,
    footprints: Path | None,
    groundtruth: Sequence[Path],
    gt_params: GroundTruthParams,
    anchor_lonlat: tuple[float, float] | None,
) -> RunInputs:
    """Read ``--detections``/``--footprints`` or ``--groundtruth`` flight directories."""
    if detections is None and not groundtruth:
        if footprints is not None:
            raise ParamError("expected --detections FILE.parquet with --footprints, got none")
        raise ParamError("expected --detections FILE.parquet or --groundtruth DIR, got neither")
    if detections is not None and groundtruth:
        raise ParamError("expected one detection source, got both --detections and --groundtruth")
    anchor = None if anchor_lonlat is None else Region("run", *anchor_lonlat)
    if groundtruth:
        if footprints is not None:
            raise ParamError(
                "expected no --footprints with --groundtruth (the flights have their own), got one"
            )
        dirs = [input_dir(d, "--groundtruth") for d in groundtruth]
        gt = GroundTruthSource.from_flight_dirs(dirs, gt_params)
        region = anchor or one_region(gt.regions)
        layers = tuple(
            SearchDir(d / LAYERS_DIR, f"the layers of flight {d} ({d / LAYERS_DIR})") for d in dirs
        )
        return RunInputs(gt, gt.footprints, region, layers)
    if detections is None:  # pragma: no cover - excluded by the checks above
        raise ParamError("expected --detections FILE.parquet, got none")
    if footprints is None:
        raise ParamError(
            "expected --footprints FRAMES.parquet with --detections (the frames say where and "
            "when each flight looked; without them no cell is ever observed), got none"
        )
    det = Detections.from_arrow(_read_table(detections, "--detections"))
    foot = read_footprints(footprints, anchor)
    return RunInputs(MemoryDetections(det), foot, anchor)


def footprint_bounds(foot: Footprints) -> tuple[float, float, float, float]:
    """The bounds of every footprint (ParamError when there are none)."""
    if len(foot) == 0:
        raise ParamError("expected --bounds or frame footprints to size the grid, got neither")
    bb = shapely.bounds(foot.polygon)
    return (float(np.nanmin(bb[:, 0])), float(np.nanmin(bb[:, 1])),
            float(np.nanmax(bb[:, 2])), float(np.nanmax(bb[:, 3])))  # fmt: skip


# --------------------------------------------------------------------- plan checks


def check_grid_sizes(
    plan: Plan, bounds_m: tuple[float, float, float, float], max_cells: int = MAX_GRID_CELLS
) -> None:
    """Refuse a matrix grid of more than ``max_cells`` cells over ``bounds_m``."""
    for node in plan.nodes:
        for t in node.types:
            if t.kind is not Matrix or t.cell_m is None:
                continue
            g = Grid.covering(bounds_m, t.cell_m)
            n = g.n_rows * g.n_cols
            if n > max_cells:
                w, h = bounds_m[2] - bounds_m[0], bounds_m[3] - bounds_m[1]
                raise ParamError(
                    f"expected a grid of at most {max_cells:,} cells, got {n:,} for "
                    f"{node.label} ({t.cell_m:g} m cells over {w:.0f} x {h:.0f} m); "
                    "use a larger cell"
                )


def needs_region(plan: Plan, formats: Sequence[str]) -> bool:
    """Whether the region anchor matters: GeoJSON output, or a lon/lat layer to import."""
    imports = [n.params.path for n in plan.nodes if n.op == "Import"]
    return "geojson" in formats or any(kind_of(p) != "png" for p in imports)


def kinds(plan: Plan) -> dict[str, type]:
    """The frame type of every named dataframe."""
    return {name: plan.type_of(ref).kind for name, ref in plan.names.items()}


# ------------------------------------------------------------------------ running


def run_batches(
    ex: Executor, flights: Sequence[str], progress: Progress | None = None
) -> dict[str, Frame]:
    """Run each flight as one batch (one empty batch when there are none)."""
    if progress is not None:
        progress(0, len(flights))
    results = ex.run_batch([]) if not flights else {}
    for k, f in enumerate(flights):
        results = ex.run_batch([f])
        if progress is not None:
            progress(k + 1, len(flights))
    return {name: o.frame for name, o in results.items()}


def run_memory(
    project: Project,
    inputs: RunInputs,
    params: RunParams,
    out: Path,
    progress: Progress | None = None,
) -> dict[str, Frame]:
    """Plan ``project``, check everything, run it over ``inputs`` and write ``out``."""
    source: DetectionSource = inputs.source
    if params.models:
        source = AliasedDetections(source, params.models)
    plan = plan_project(
        project,
        PlanParams(default_cell_m=params.cell_m),
        models=source.models(),
        check_files=True,
        search_dirs=inputs.layer_dirs,
        model_hint=MODEL_HINT,
    )
    check_out_dir(out, output_files(kinds(plan), params.formats))
    bounds = params.bounds_m or footprint_bounds(inputs.footprints)
    check_grid_sizes(plan, bounds, params.max_cells)
    region = inputs.region
    if region is None:
        if needs_region(plan, params.formats):
            raise ParamError(
                "expected --anchor LON,LAT (the region the detections' metres are in) for "
                "GeoJSON output or a lon/lat Import, got none"
            )
        region = Region("local", 0.0, 0.0)
    ctx = MemoryContext.from_tables(source, inputs.footprints, bounds_m=bounds, region=region)
    foot = inputs.footprints
    order = np.argsort(foot.t, kind="stable")
    flights = list(dict.fromkeys(foot.flight_id[order].tolist()))
    frames = run_batches(Executor(plan, ctx, persist=False), flights, progress)
    write_outputs(frames, out, region, params.formats)
    return frames
