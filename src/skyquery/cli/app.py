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
    "region",
    "process",
    "schedule_sim",
    "detect",
    "serve",
    "fly",
    "fleet",
    "vehicle_sim",
    "loop",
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
    """Run the CLI; returns (and, as a script, exits with) the exit code.

    Ctrl-C anywhere in a command exits 130 with one ``error: interrupted`` line (the
    shell's convention for SIGINT); the commands that write folders write them under a
    temporary name, so an interrupted one leaves nothing that looks complete.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    _state["debug"] = "--debug" in args
    try:
        return _finish(_dispatch(args), argv)
    except KeyboardInterrupt:
        # typer turns Ctrl-C inside a command into Exit(130); this catches the rest
        # (while the command is being set up, or while an error is printed).
        return _finish(_interrupted(), argv)


def _dispatch(args: list[str]) -> int:
    command = typer.main.get_command(app)
    try:
        rv = command.main(args=args, prog_name="skyquery", standalone_mode=False)
    except typer.Exit as e:
        rv = int(e.exit_code or 0)
    except click_exc.NoArgsIsHelpError as e:
        # ``skyquery`` alone: the help, as ``skyquery --help`` prints it, not an error.
        typer.echo(e.ctx.get_help())
        return 0
    except click_exc.UsageError as e:
        typer.echo(f"error: {e.format_message()}", err=True)
        return 2
    except typer.Abort:
        typer.echo("error: aborted", err=True)
        return 1
    except SkyQueryError as e:
        if _state["debug"]:
            raise
        typer.echo(f"error: {e}", err=True)
        return 2
    except BrokenPipeError:
        return 0
    # Outside standalone mode typer *returns* the code of an Exit raised inside a
    # command (130 for Ctrl-C) instead of raising it; a command itself returns None.
    code = rv if isinstance(rv, int) and not isinstance(rv, bool) else 0
    if code == EXIT_INTERRUPTED:
        return _interrupted()
    return code


#: The exit code of a command stopped by Ctrl-C (128 + SIGINT), as shells report it.
EXIT_INTERRUPTED = 130


def _interrupted() -> int:
    typer.echo("error: interrupted (Ctrl-C)", err=True)
    return EXIT_INTERRUPTED


def _finish(code: int, argv: Sequence[str] | None) -> int:
    if argv is None:
        sys.exit(code)
    return code


if __name__ == "__main__":  # pragma: no cover
    main()
