"""``skyquery check PROGRAM...``: check the syntax and names of DSL programs."""

from __future__ import annotations

from pathlib import Path

import typer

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
        """Check DSL programs, in order, as one project: syntax and dataframe names.

        A program may use a dataframe that an earlier program defines, so give the programs
        in project order. Prints "ok: N statements in M programs", or the first error with its
        line, a caret and a hint, and exits 2. Operator signatures, types, models and imported
        files are not checked yet: those checks arrive with the planner.

        Example:

          skyquery check parking.sky pedestrians.sky hazards.sky
        """
        project = load_project(programs)
        n, m = project.n_statements, len(project.programs)
        typer.echo(f"ok: {n} statement{'s' * (n != 1)} in {m} program{'s' * (m != 1)}")
