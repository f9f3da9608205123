"""``skyquery run PROGRAM...``: run DSL programs over flights and write every dataframe."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.progress import Progress, TaskID

from skyquery.cli.progress import progress_bar
from skyquery.engine.context import parse_model_aliases
from skyquery.engine.ops.detection import GroundTruthParams
from skyquery.engine.outputs import OUTPUT_FORMATS, check_out_dir, describe, parse_formats
from skyquery.engine.project import load_project, redefinitions
from skyquery.engine.runner import RunParams, memory_inputs, run_memory
from skyquery.errors import ParamError


def _numbers(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != n:
        raise ParamError(f"expected {what} as {n} comma-separated numbers, got {text!r}")
    return vals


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
            None,
            "--footprints",
            help="Parquet of frames: flight_id, frame_idx, t, footprint_wkb (region metres), "
            "or the GeoParquet of 'skyquery export --table frames' (with --anchor).",
        ),
        groundtruth: list[Path] = typer.Option(
            [], "--groundtruth", help="A simulated flight directory (repeatable): 'groundtruth'."
        ),
        model: list[str] = typer.Option(
            [],
            "--model",
            help="NAME=MODEL (repeatable): run the program's model NAME on MODEL, "
            "e.g. car_model=groundtruth.",
        ),
        fmt: str = typer.Option(
            "parquet",
            "--format",
            help=f"Output formats, comma-separated: {', '.join(OUTPUT_FORMATS)}.",
        ),
        jitter_m: float = typer.Option(0.0, "--jitter-m", help="Ground-truth position noise."),
        miss_rate: float = typer.Option(0.0, "--miss-rate", help="Ground-truth miss rate."),
        seed: int = typer.Option(0, "--seed", help="Seed of the ground-truth noise (>= 0)."),
        bounds: str | None = typer.Option(
            None, "--bounds", help="xmin,ymin,xmax,ymax in metres (default: the footprints')."
        ),
        anchor: str | None = typer.Option(
            None,
            "--anchor",
            help="Region anchor lon,lat (default: the region in the flights' flight.json).",
        ),
        cell: float = typer.Option(5.0, "--cell", help="Default grid cell in metres (>= 0.1)."),
        store: Path | None = typer.Option(
            None, "--store", help="A project store (DuckDB): run over its flights, keep state."
        ),
    ) -> None:
        """Run programs (one project) flight by flight and write each named dataframe.

        Each flight is one incremental batch. Every dataframe the programs name is written
        to OUT as NAME.parquet (and, with --format, NAME.geojson in WGS84 with the columns
        a map shows, and NAME.csv); a Sequences dataframe also gets NAME.detections.parquet.
        stdout lists "name, type, rows". Detections come from a Parquet file (--detections,
        with the frames' footprints from --footprints) or from simulated flights
        (--groundtruth, the 'groundtruth' model with optional noise; the region and the
        Import layers come from each flight's flight.json and layers/ folder).

        An Import path is looked up in the program's folder, then in each flight's layers/
        folder, then (with --store) in the store's layers of the region. A program that
        names a model the source lacks ('car_model') runs on the ground truth with
        --model car_model=groundtruth.

        Example:

          skyquery run parking.sky --groundtruth f1 --model car_model=groundtruth

          skyquery run parking.sky --store project.duckdb --format parquet,csv

        With --store, every stored flight not processed before is one batch, detections
        come from the store's detections table (or 'groundtruth' from a simulated flight's
        folder), and the operators' state is kept in the store: a second run after a new
        ingest processes only the new flight. The outputs and the state are written
        together: if writing fails, neither changes.
        """
        check_out_dir(out, ())  # an existing file for --out: refused before any work
        project = load_project(programs)
        for w in redefinitions(project):
            typer.echo(f"warning: {w}", err=True)
        params = RunParams(
            cell_m=cell,
            bounds_m=None if bounds is None else _numbers(bounds, 4, "--bounds"),  # type: ignore[arg-type]
            formats=parse_formats(fmt),
            models=parse_model_aliases(model),
            anchor_lonlat=None if anchor is None else _numbers(anchor, 2, "--anchor"),  # type: ignore[arg-type]
        )
        gtp = GroundTruthParams(jitter_m=jitter_m, miss_rate=miss_rate, seed=seed)
        bar = _LazyBar()
        try:
            if store is not None:
                if detections is not None or footprints is not None or groundtruth:
                    raise ParamError(
                        "expected --store or --detections/--footprints/--groundtruth, got both"
                    )
                if anchor is not None:
                    raise ParamError(
                        "expected no --anchor with --store (the store has the region), got one"
                    )
                from skyquery.pipeline.context import run_store

                frames, new, total = run_store(project, store, out, params, gtp, bar.tick)
                bar.close()
                typer.echo(
                    f"processed {new} new flight{'s' * (new != 1)} ({total} in all)", err=True
                )
            else:
                inputs = memory_inputs(
                    detections=detections,
                    footprints=footprints,
                    groundtruth=groundtruth,
                    gt_params=gtp,
                    anchor_lonlat=params.anchor_lonlat,
                )
                frames = run_memory(project, inputs, params, out, bar.tick)
        finally:
            bar.close()
        for line in describe(frames):
            typer.echo(line)


class _LazyBar:
    """A progress bar that appears once the flights start (not while inputs are checked)."""

    def __init__(self) -> None:
        self.bar: Progress | None = None
        self.task: TaskID | None = None

    def tick(self, done: int, total: int) -> None:
        """Show ``done`` of ``total`` flights."""
        if self.bar is None:
            self.bar = progress_bar()
            self.bar.start()
            self.task = self.bar.add_task("flights", total=max(total, 1))
        if self.task is not None:
            self.bar.update(self.task, completed=done)

    def close(self) -> None:
        """Stop the bar (if it started)."""
        if self.bar is not None:
            self.bar.stop()
            self.bar = None
