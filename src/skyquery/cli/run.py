"""``skyquery run PROGRAM...``: run DSL programs over flights and write every dataframe."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import shapely
import typer

from skyquery.cli.progress import progress_bar
from skyquery.engine.context import DetectionSource, MemoryContext
from skyquery.engine.execute import Executor, Output
from skyquery.engine.frames import Detections, Footprints, Sequences
from skyquery.engine.ops.detection import GroundTruthParams, GroundTruthSource
from skyquery.engine.plan import PlanParams, plan_project
from skyquery.engine.project import Project, load_project
from skyquery.errors import ParamError
from skyquery.geo.crs import Region


def _numbers(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != n:
        raise ParamError(f"expected {what} as {n} comma-separated numbers, got {text!r}")
    return vals


def _read_table(path: Path, what: str) -> pa.Table:
    try:
        return pq.read_table(path)
    except (OSError, ValueError) as e:
        raise ParamError(f"expected a readable Parquet file of {what} at {path}, got: {e}") from e


def register(app: typer.Typer) -> None:
    """Add the ``run`` command to ``app``."""

    @app.command("run")
    def run(
        programs: list[Path] = typer.Argument(
            ..., metavar="PROGRAM", help="Program files (.sky), in project order."
        ),
        out: Path = typer.Option(Path("out"), "--out", help="Folder for the outputs."),
        detections: Path | None = typer.Option(
            None, "--detections", help="Parquet of detections (the engine's Detections columns)."
        ),
        footprints: Path | None = typer.Option(
            None, "--footprints", help="Parquet of frames: flight_id, frame_idx, t, footprint_wkb."
        ),
        groundtruth: list[Path] = typer.Option(
            [], "--groundtruth", help="A simulated flight directory (repeatable): 'groundtruth'."
        ),
        jitter_m: float = typer.Option(0.0, "--jitter-m", help="Ground-truth position noise."),
        miss_rate: float = typer.Option(0.0, "--miss-rate", help="Ground-truth miss rate."),
        seed: int = typer.Option(0, "--seed", help="Seed of the ground-truth noise."),
        bounds: str | None = typer.Option(
            None, "--bounds", help="xmin,ymin,xmax,ymax in metres (default: the footprints')."
        ),
        anchor: str = typer.Option("0,0", "--anchor", help="Region anchor lon,lat (GeoJSON)."),
        cell: float = typer.Option(5.0, "--cell", help="Default grid cell in metres."),
        store: Path | None = typer.Option(
            None, "--store", help="A project store (DuckDB): run over its flights, keep state."
        ),
    ) -> None:
        """Run programs (one project) flight by flight and write each named dataframe.

        Each flight is one incremental batch. Every dataframe the programs name is written
        to OUT as NAME.geojson (WGS84), NAME.parquet and NAME.csv; stdout lists
        "name, type, rows". Detections come from a Parquet file (--detections, with the
        frames' footprints from --footprints) or from simulated flights (--groundtruth, the
        'groundtruth' model with optional noise).

        Example:

          skyquery run parking.sky --groundtruth flights/f1 --groundtruth flights/f2 --out out

          skyquery run parking.sky --store project.duckdb --out out

        With --store, every stored flight not processed before is one batch, detections
        come from the store's detections table (or 'groundtruth' from a simulated flight's
        folder), and the operators' state is kept in the store: a second run after a new
        ingest processes only the new flight.
        """
        project = load_project(programs)
        if store is not None:
            if detections is not None or footprints is not None or groundtruth:
                raise ParamError(
                    "expected --store or --detections/--footprints/--groundtruth, got both"
                )
            gtp = GroundTruthParams(jitter_m=jitter_m, miss_rate=miss_rate, seed=seed)
            b_store = None if bounds is None else _numbers(bounds, 4, "--bounds")
            _run_store(project, store, out, cell, gtp, b_store)
            return
        plan = plan_project(project, PlanParams(default_cell_m=cell), check_files=True)
        sources: list[DetectionSource] = []
        foots: list[Footprints] = []
        if groundtruth:
            gt = GroundTruthSource.from_flight_dirs(
                groundtruth, GroundTruthParams(jitter_m=jitter_m, miss_rate=miss_rate, seed=seed)
            )
            sources.append(gt)
            foots.append(gt.footprints)
        if detections is not None:
            from skyquery.engine.context import MemoryDetections

            sources.append(
                MemoryDetections(Detections.from_arrow(_read_table(detections, "detections")))
            )
        if footprints is not None:
            foots.append(Footprints.from_arrow(_read_table(footprints, "footprints")))
        if not sources:
            raise ParamError("expected --detections FILE.parquet or --groundtruth DIR, got neither")
        if len(sources) > 1:
            raise ParamError(
                "expected one detection source, got both --detections and --groundtruth"
            )
        foot = Footprints.concat(foots)
        if bounds is not None:
            b = _numbers(bounds, 4, "--bounds")
        elif len(foot):
            bb = shapely.bounds(foot.polygon)
            b = (
                float(bb[:, 0].min()),
                float(bb[:, 1].min()),
                float(bb[:, 2].max()),
                float(bb[:, 3].max()),
            )
        else:
            raise ParamError("expected --bounds or frame footprints to size the grid, got neither")
        lon, lat = _numbers(anchor, 2, "--anchor")
        region = Region("run", lon, lat)
        ctx = MemoryContext.from_tables(sources[0], foot, bounds_m=b, region=region)  # type: ignore[arg-type]
        order = np.argsort(foot.t, kind="stable")
        flights = list(dict.fromkeys(foot.flight_id[order].tolist()))
        ex = Executor(plan, ctx, persist=False)
        results = {}
        with progress_bar() as bar:
            task = bar.add_task("flights", total=max(len(flights), 1))
            for f in flights:
                results = ex.run_batch([f])
                bar.advance(task)
            if not flights:
                results = ex.run_batch([])
        _write_outputs(results, out, region)


def _write_outputs(results: dict[str, Output], out: Path, region: Region) -> None:
    """Each named dataframe as GeoJSON, Parquet and CSV; stdout lists name, type, rows."""
    out.mkdir(parents=True, exist_ok=True)
    for name, o in results.items():
        frame = o.frame
        (out / f"{name}.geojson").write_text(
            json.dumps(frame.to_geojson(region)) + "\n", encoding="utf-8"
        )
        pq.write_table(frame.to_arrow(), out / f"{name}.parquet")
        frame.to_csv(out / f"{name}.csv")
        if isinstance(frame, Sequences):
            pq.write_table(frame.detection_table(), out / f"{name}.detections.parquet")
        typer.echo(f"{name}\t{type(frame).__name__}\t{len(frame)}")


def _run_store(
    project: Project,
    store: Path,
    out: Path,
    cell: float,
    gtp: GroundTruthParams,
    bounds_m: tuple[float, ...] | None,
) -> None:
    """``run --store``: new stored flights as batches, state kept in the store."""
    from skyquery.pipeline.context import store_context
    from skyquery.store.catalog import Catalog

    if not store.is_file():
        raise ParamError(f"expected a store at {store}, found no such file")
    with Catalog.open(store) as cat:
        ctx = store_context(cat, bounds_m=bounds_m, groundtruth=gtp)  # type: ignore[arg-type]
        plan = plan_project(
            project,
            PlanParams(default_cell_m=cell),
            models=ctx.detections.models(),
            check_files=True,
        )
        ex = Executor(plan, ctx, persist=True)
        todo = [r.id for r in cat.list_flights() if r.id not in ex.flights]
        results: dict[str, Output] = {}
        with progress_bar() as bar:
            task = bar.add_task("flights", total=max(len(todo), 1))
            for f in todo:
                results = ex.run_batch([f])
                bar.advance(task)
            if not todo:
                results = ex.run_batch([])
        typer.echo(
            f"processed {len(todo)} new flight{'s' * (len(todo) != 1)} ({len(ex.flights)} in all)",
            err=True,
        )
        _write_outputs(results, out, ctx.region)
