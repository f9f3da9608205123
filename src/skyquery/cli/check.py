"""``skyquery check PROGRAM...``: check the syntax, names and types of DSL programs."""

from __future__ import annotations

import tempfile
from pathlib import Path

import typer

from skyquery.engine.context import parse_model_aliases
from skyquery.engine.plan import plan_project
from skyquery.engine.project import load_project, redefinitions
from skyquery.engine.runner import MODEL_HINT, input_file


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
        model: list[str] = typer.Option(
            [],
            "--model",
            help="NAME=MODEL (repeatable, with --store): NAME is served by MODEL, "
            "e.g. car_model=groundtruth.",
        ),
    ) -> None:
        """Check DSL programs, in order, as one project: syntax, names and types.

        A program may use a dataframe that an earlier program defines, so give the programs
        in project order. Every call is checked against its operator's signature (operand
        types, arity, aggregator and model names, predicate columns, matrix grids, cells of
        at least 0.1 m). Prints "ok: N statements in M programs", or the first error with
        its line, a caret and a hint, and exits 2. A name defined twice is allowed (later
        uses see the new definition) and printed as a warning on stderr. With --store, it
        also checks that every ObjectDetection model is registered (has detections in the
        store, is 'groundtruth', or is mapped with --model) and that every Import file
        exists (in the program's folder, a flight's layers/ folder or the store's layers),
        reporting those faults in the same file:line:col form.

        Example:

          skyquery check parking.sky pedestrians.sky hazards.sky

          skyquery check parking.sky --store p.duckdb --model car_model=groundtruth
        """
        project = load_project(programs)
        aliases = parse_model_aliases(model)
        for w in redefinitions(project):
            typer.echo(f"warning: {w}", err=True)
        if store is None:
            plan_project(project)
        else:
            from skyquery.engine.context import AliasedDetections
            from skyquery.pipeline.context import StoreDetections, store_search_dirs
            from skyquery.store.catalog import Catalog

            input_file(store, "--store")
            with (
                Catalog.open(store, read_only=True) as cat,
                tempfile.TemporaryDirectory(prefix="skyquery-layers-") as tmp,
            ):
                source = AliasedDetections(StoreDetections(cat), aliases)
                regions = cat.list_regions()
                dirs = store_search_dirs(cat, regions[0], Path(tmp)) if regions else []
                plan_project(
                    project,
                    models=source.models(),
                    check_files=True,
                    search_dirs=dirs,
                    model_hint=MODEL_HINT,
                )
        n, m = project.n_statements, len(project.programs)
        typer.echo(f"ok: {n} statement{'s' * (n != 1)} in {m} program{'s' * (m != 1)}")
