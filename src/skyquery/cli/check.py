"""``skyquery check PROGRAM...``: check the syntax, names and types of DSL programs."""

from __future__ import annotations

from pathlib import Path

import typer

from skyquery.engine.plan import plan_project
from skyquery.engine.project import load_project


def register(app: typer.Typer) -> None:
    """Add the ``check`` command to ``app``."""

    @app.command("check")
    def check(
        programs: list[Path] = typer.Argument(
            ...,
            metavar="PROGRAM",
            help="Program files (.sky), in project order: later ones may use earlier names.",
        ),
        store: Path | None = typer.Option(
            None, "--store", help="A project store: also check model names and Import files."
        ),
    ) -> None:
        """Check DSL programs, in order, as one project: syntax, names and types.

        A program may use a dataframe that an earlier program defines, so give the programs
        in project order. Every call is checked against its operator's signature (operand
        types, arity, aggregator and model names, predicate columns, matrix grids). Prints
        "ok: N statements in M programs", or the first error with its line, a caret and a
        hint, and exits 2. With --store, it also checks that every ObjectDetection model is
        registered (has detections in the store, or is 'groundtruth') and that every Import
        file exists, reporting those faults in the same file:line:col form.

        Example:

          skyquery check parking.sky pedestrians.sky hazards.sky

          skyquery check parking.sky --store project.duckdb
        """
        project = load_project(programs)
        if store is None:
            plan_project(project)
        else:
            from skyquery.pipeline.context import StoreDetections
            from skyquery.store.catalog import Catalog

            with Catalog.open(store, read_only=True) as cat:
                models = StoreDetections(cat).models()
            plan_project(project, models=models, check_files=True)
        n, m = project.n_statements, len(project.programs)
        typer.echo(f"ok: {n} statement{'s' * (n != 1)} in {m} program{'s' * (m != 1)}")
