"""``skyquery telemetry``: read any telemetry file and print it as normalised CSV."""

from __future__ import annotations

import io
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import typer

from skyquery.errors import TelemetryWarning
from skyquery.flight.telemetry.formats import AUTO, FORMATS, format_names, formats_in_words


def _format_option(value: str) -> str:
    """``--format``'s value when it names a row of the formats table (or auto)."""
    if value not in format_names():
        raise typer.BadParameter(f"expected one of {', '.join(format_names())}, got {value!r}")
    return value


def _format_help() -> str:
    """The help of ``--format``: auto, then one line per row of the formats table."""
    rows = "; ".join(f"{f.name}: {f.doc.rstrip('.')}" for f in FORMATS.values())
    return f"The input format: {AUTO} detects it; {rows}."


@contextmanager
def telemetry_warnings() -> Iterator[None]:
    """Show each TelemetryWarning raised inside as one ``warning: ...`` line on stderr.

    The lines come when the block ends without an error (an error's one line is
    then all that is printed); other warnings go back to Python's machinery.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TelemetryWarning)
        yield
    for w in caught:
        if issubclass(w.category, TelemetryWarning):
            typer.echo(f"warning: {w.message}", err=True)
        else:  # not ours: hand it back to the normal warning machinery
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def register(app: typer.Typer) -> None:
    """Add the ``telemetry`` command to ``app``."""

    @app.command("telemetry")
    def telemetry(
        file: Path = typer.Argument(
            ..., help=f"The telemetry: {formats_in_words()} (a folder of them)."
        ),
        format: str = typer.Option(
            AUTO,
            "--format",
            "-f",
            parser=_format_option,
            metavar=f"<{'|'.join(format_names())}>",
            help=_format_help(),
        ),
        start: str | None = typer.Option(
            None,
            "--start",
            help=(
                "When a file without dates started recording: ISO 8601 "
                "(2023-05-21T14:30:15Z; no zone means UTC) or Unix seconds."
            ),
        ),
    ) -> None:
        """Print telemetry as CSV: t,lon,lat,alt_m,yaw_deg, then the format's extra columns.

        t is Unix seconds (UTC), alt_m metres above take-off, yaw_deg degrees
        clockwise from north (empty when unknown). A file without dates (older
        DJI SRTs, the DJI flight-log CSV) takes its start from --start, else the
        creation time of the video beside it (same name, .MP4/.MOV), else a date
        in its name (DJI_20230521143015_0001.SRT); with none of them t is
        seconds since the recording started, and a warning says so. Skipped
        blocks are reported on stderr as warnings.

        Example:

          skyquery telemetry DJI_0001.SRT > telemetry.csv

          skyquery telemetry DJI_0001.SRT --start 2023-05-21T14:30:15Z

          skyquery telemetry photos/ --format exif
        """
        from skyquery.flight.telemetry import parse_start, read_telemetry, resolve_clock, write_csv
        from skyquery.flight.telemetry.clock import relative_clock_message

        start_t = None if start is None else parse_start(start)
        with telemetry_warnings():
            tel = resolve_clock(read_telemetry(file, format=format), file, start_t=start_t)
            if tel.clock == "relative":
                warnings.warn(relative_clock_message(tel), TelemetryWarning, stacklevel=1)
        buf = io.StringIO()
        write_csv(tel, buf)
        typer.echo(buf.getvalue(), nl=False)
