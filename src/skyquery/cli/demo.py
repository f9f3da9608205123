"""``skyquery demo``: the closed sensing loop on a simulated city (grows with each issue)."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    """Add the ``demo`` command to ``app``."""

    @app.command("demo")
    def demo() -> None:
        """Run the closed sensing loop on a simulated city, with the web UI.

        Example:

          skyquery demo
        """
        typer.echo(
            "The SkyQuery demo (simulate a city, fly, align, query, route) arrives with the\n"
            "world-simulator issue; it is not built yet. What works today:\n"
            "  skyquery telemetry FILE      read DJI SRT / CSV / GPX / EXIF telemetry\n"
            "  skyquery ingest FLIGHT_DIR   store a flight directory in the catalog\n"
            "  skyquery --help              every command, each with an example"
        )
