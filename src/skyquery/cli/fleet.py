"""``skyquery fleet``: fly N route files at once, on N simulated vehicles or N links."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from skyquery.cli.progress import progress_bar


def register(app: typer.Typer) -> None:
    """Add the ``fleet`` command to ``app``."""

    @app.command("fleet")
    def fleet(
        routes: Path = typer.Option(
            ..., "--routes", help="A folder of route files, one per drone."
        ),
        out: Path = typer.Option(
            ..., "--out", help="Folder to write (new or empty): OUT/<drone>/<flight id>/."
        ),
        connect: list[str] | None = typer.Option(
            None,
            "--connect",
            help="One connection string per route, in file-name order (repeat the option). "
            "Default: simulate one vehicle per route here.",
        ),
        world: Path | None = typer.Option(
            None, "--world", help="A world file: video, and the marker landing on its pad."
        ),
        video: bool = typer.Option(
            False, "--video/--no-video", help="Render the survey videos (needs --world)."
        ),
        scale: float = typer.Option(0.5, "--scale", help="Video camera scale (0.5 = 960x540)."),
        speedup: float = typer.Option(
            20.0, "--speedup", help="Simulated seconds per wall second (1 with real vehicles)."
        ),
        seed: int = typer.Option(0, "--seed", help="Seed of the simulated vehicles (>= 0)."),
        events_json: bool = typer.Option(False, "--json", help="Print every event as JSON."),
    ) -> None:
        """Fly every route of a folder at once; one flight directory per landing.

        Without --connect each route gets a simulated vehicle on its own pad (10 m apart,
        east of the depot), all on one accelerated clock.

        Example:

        \b
          skyquery route --problem examples/problems/parking_three_drones.json --anchor -83.538,41.653 --alt 40 --routes-out routes/
          skyquery fleet --routes routes/ --out flights/ --speedup 30
        """  # noqa: E501
        from skyquery.errors import ParamError
        from skyquery.fleet.fleet_run import FleetParams, fly_fleet, read_routes_dir
        from skyquery.fleet.mission import MissionEvent, State

        if seed < 0:
            raise ParamError(f"expected --seed >= 0, got {seed}")
        plans = read_routes_dir(routes)
        w = None
        if world is not None:
            from skyquery.sim.worldfile import load_world

            w = load_world(world)
        p = FleetParams(speedup=speedup, seed=seed, video=video, video_scale=scale)
        with progress_bar() as bar:
            task = bar.add_task("flying", total=len(plans))

            def show(ev: MissionEvent) -> None:
                if events_json:
                    bar.console.print(json.dumps(ev.to_dict()), markup=False, highlight=False)
                if ev.state in (State.IDLE.value, State.FAILED.value):
                    bar.advance(task)

            res = fly_fleet(plans, out, p, connect=connect or None, world=w, on_event=show)
        for r in res:
            typer.echo(f"{r.drone}\t{r.state.value}\t{r.flight_dir or r.reason}")
