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
    ) -> None:
        """Check DSL programs, in order, as one project: syntax, names and types.

        A program may use a dataframe that an earlier program defines, so give the programs
        in project order. Every call is checked against its operator's signature (operand
        types, arity, aggregator and model names, predicate columns, matrix grids). Prints
        "ok: N statements in M programs", or the first error with its line, a caret and a
        hint, and exits 2. Registered model names and Import files need the store; those
        checks arrive with the planner's --store option.

        Example:

          skyquery check parking.sky pedestrians.sky hazards.sky
        """
        project = load_project(programs)
        plan_project(project)
        n, m = project.n_statements, len(project.programs)
        typer.echo(f"ok: {n} statement{'s' * (n != 1)} in {m} program{'s' * (m != 1)}")
