"""``skyquery telemetry``: read any telemetry file and print it as normalised CSV."""

from __future__ import annotations

import io
import warnings
from enum import StrEnum
from pathlib import Path

import typer

from skyquery.errors import TelemetryWarning


class _Format(StrEnum):
    auto = "auto"
    srt = "srt"
    csv = "csv"
    gpx = "gpx"
    exif = "exif"


def register(app: typer.Typer) -> None:
    """Add the ``telemetry`` command to ``app``."""

    @app.command("telemetry")
    def telemetry(
        file: Path = typer.Argument(
            ..., help="A DJI .SRT, a telemetry or DJI flight-log CSV, a .gpx, or a JPEG folder."
        ),
        format: _Format = typer.Option(
            _Format.auto, "--format", "-f", help="The input format; auto detects it."
        ),
    ) -> None:
        """Print telemetry as CSV: t,lon,lat,alt_m,yaw_deg, then the format's extra columns.

        t is Unix seconds (UTC), alt_m metres above take-off, yaw_deg degrees
        clockwise from north (empty when unknown). Skipped blocks are reported
        on stderr as warnings.

        Example:

          skyquery telemetry DJI_0001.SRT > telemetry.csv

          skyquery telemetry photos/ --format exif
        """
        from skyquery.flight.telemetry import read_telemetry, write_csv

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", TelemetryWarning)
            tel = read_telemetry(file, format=format.value)
        for w in caught:
            if issubclass(w.category, TelemetryWarning):
                typer.echo(f"warning: {w.message}", err=True)
            else:  # not ours: hand it back to the normal warning machinery
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        buf = io.StringIO()
        write_csv(tel, buf)
        typer.echo(buf.getvalue(), nl=False)
