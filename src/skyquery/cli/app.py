"""The ``skyquery`` command line: one typer app, one thin module per command group.

User errors (:class:`skyquery.errors.SkyQueryError` and usage errors) print one
``error: ...`` line on stderr and exit 2. Anything else is a bug: it keeps its
traceback and exits 1. ``--debug`` shows the traceback for user errors too.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

import typer

try:  # typer >= 0.22 vendors click; older ones use the click package
    from typer._click import exceptions as click_exc
except ImportError:  # pragma: no cover
    from click import exceptions as click_exc  # type: ignore[no-redef]

from skyquery import __version__
from skyquery.errors import SkyQueryError

app = typer.Typer(
    name="skyquery",
    help=(
        "SkyQuery: sensing with aerial drone video.\n\n"
        "Example:\n\n  skyquery telemetry flight.SRT > telemetry.csv"
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

#: Command modules under ``skyquery.cli``; each defines ``register(app)``.
COMMAND_MODULES: tuple[str, ...] = (
    "demo",
    "ingest",
    "check",
    "run",
    "telemetry",
    "route",
    "simulate",
    "track",
    "align",
    "schedule_sim",
)

_state = {"debug": False}


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"skyquery {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version_callback, is_eager=True, help="Print the version."
    ),
    debug: bool = typer.Option(False, "--debug", help="Show tracebacks for user errors."),
) -> None:
    """SkyQuery: sensing with aerial drone video."""
    _state["debug"] = debug


for _name in COMMAND_MODULES:
    importlib.import_module(f"skyquery.cli.{_name}").register(app)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns (and, as a script, exits with) the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    _state["debug"] = "--debug" in args
    command = typer.main.get_command(app)
    try:
        command.main(args=args, prog_name="skyquery", standalone_mode=False)
    except typer.Exit as e:
        return _finish(int(e.exit_code or 0), argv)
    except click_exc.UsageError as e:
        typer.echo(f"error: {e.format_message()}", err=True)
        return _finish(2, argv)
    except typer.Abort:
        typer.echo("error: aborted", err=True)
        return _finish(1, argv)
    except SkyQueryError as e:
        if _state["debug"]:
            raise
        typer.echo(f"error: {e}", err=True)
        return _finish(2, argv)
    except BrokenPipeError:
        return _finish(0, argv)
    return _finish(0, argv)


def _finish(code: int, argv: Sequence[str] | None) -> int:
    if argv is None:
        sys.exit(code)
    return code


if __name__ == "__main__":  # pragma: no cover
    main()
