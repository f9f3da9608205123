"""``skyquery process FLIGHT...``: ingest, align, detect and update the programs, resumably."""

from __future__ import annotations

from pathlib import Path

import typer

from skyquery.cli.ingest import DEFAULT_STORE
from skyquery.cli.progress import progress_bar
from skyquery.errors import ParamError


def register(app: typer.Typer) -> None:
    """Add the ``process`` command to ``app``."""

    @app.command("process")
    def process(
        flights: list[Path] = typer.Argument(
            ..., metavar="FLIGHT", help="Flight directories, in flight order."
        ),
        store: Path = typer.Option(
            Path(DEFAULT_STORE), "--store", help="The project store (created when missing)."
        ),
        program: list[Path] = typer.Option(
            [], "--program", help="A program file (.sky) to update (repeatable, project order)."
        ),
        out: Path | None = typer.Option(
            None, "--out", help="Folder for the programs' outputs (needed with --program)."
        ),
        align: str = typer.Option(
            "fast", "--align", help="Alignment method: fast, fast-no-flow, direct or ortho-sift."
        ),
        scale: float = typer.Option(0.25, "--scale", help="Processing scale for alignment."),
        align_sample_fps: float | None = typer.Option(
            None, "--align-sample-fps", help="Align only this many frames per second."
        ),
        detect_sample_fps: float | None = typer.Option(
            None, "--detect-sample-fps", help="Detect on only this many frames per second."
        ),
        model: list[str] = typer.Option(
            [], "--model", help="NAME=MODEL (repeatable), e.g. car_model=groundtruth."
        ),
        fmt: str = typer.Option("parquet", "--format", help="Output formats, comma-separated."),
        workers: int = typer.Option(0, "--workers", help="Worker processes (0: one per CPU)."),
        processes: bool = typer.Option(
            False, "--processes", help="Run alignment and detection in a process pool."
        ),
        ray: str | None = typer.Option(
            None, "--ray", help="'auto' (a local Ray) or a cluster address: run the work there."
        ),
    ) -> None:
        """Take flights through ingest, alignment, detection and the programs' update.

        Each flight is ingested into the store, aligned (the fast method by default, each
        flight against the map of the ones before it), run through every registered
        detector the programs name, and, with --program, added to the programs' dataframes
        (an incremental batch; outputs to --out, as skyquery run writes them). Each stage
        commits with its mark, so a process killed at any point carries on when run again,
        with no duplicated and no lost rows. A flight with bad input (a corrupt video,
        telemetry that does not cover it, another region) stops with one error line; the
        others go on, and the exit code is 2 when any stopped (user error).

        Example:

          skyquery process flights/f001 flights/f002 --store city.duckdb \\
              --program examples/programs/parking.sky --out out/parking

          skyquery process flights/* --store city.duckdb --ray auto --workers 2

          skyquery process flights/f003 --store city.duckdb --program parking.sky \\
              --out out/parking --model car_model=groundtruth
        """
        from skyquery.engine.context import parse_model_aliases
        from skyquery.engine.outputs import check_out_dir, parse_formats
        from skyquery.engine.project import load_project
        from skyquery.engine.runner import RunParams
        from skyquery.pipeline.executors import make_executor
        from skyquery.pipeline.process import STAGES, ProcessParams, process_flights

        if ray is not None and processes:
            raise ParamError("expected --ray or --processes, got both")
        aliases = parse_model_aliases(model)
        params = ProcessParams(
            method=align,
            scale=scale,
            align_sample_fps=align_sample_fps,
            detect_sample_fps=detect_sample_fps,
            models=aliases,
        )
        project = load_project(program) if program else None
        if project is None and out is not None:
            raise ParamError("expected --out only with --program, got --out alone")
        if project is not None:
            if out is None:
                raise ParamError("expected --out for the programs' outputs, got none")
            check_out_dir(out, ())
        run_params = RunParams(formats=parse_formats(fmt), models=aliases)
        kind = "ray" if ray is not None else "processes" if processes else "inprocess"
        executor = make_executor(kind, workers=workers, ray=ray or "auto")
        bar = progress_bar()
        tasks = {s: bar.add_task(s, total=None) for s in STAGES}

        def tick(stage: str, done: int, total: int) -> None:
            bar.update(tasks[stage], completed=done, total=max(total, 1))

        try:
            with bar:
                report = process_flights(
                    flights,
                    store,
                    params=params,
                    project=project,
                    out=out,
                    run_params=run_params,
                    executor=executor,
                    progress=tick,
                )
        finally:
            executor.close()
        for o in report.flights:
            if o.error is not None:
                typer.echo(f"error: {o.error}", err=True)
            else:
                stages = ", ".join(f"{s} {v}" for s, v in o.stages.items())
                typer.echo(f"{o.flight_id}: {stages}")
        if project is not None:
            typer.echo(
                f"programs: {report.engine_new} new flight{'s' * (report.engine_new != 1)} "
                f"({report.engine_total} in all); outputs in {out}"
            )
        if report.failed:
            raise typer.Exit(2)
