"""``skyquery simulate``: fly a simulated drone over a world and write a flight directory."""

from __future__ import annotations

from pathlib import Path

import typer

from skyquery.cli.progress import progress_bar


def register(app: typer.Typer) -> None:
    """Add the ``simulate`` command to ``app``."""

    @app.command("simulate")
    def simulate(
        world: Path = typer.Option(..., "--world", help="World JSON (seed, size_m, layers)."),
        route: Path = typer.Option(..., "--route", help="Route JSON ({'waypoints_m': ...})."),
        minutes: float = typer.Option(2.0, "--minutes", help="Flight duration in minutes."),
        out: Path = typer.Option(..., "--out", help="Flight directory to write."),
        seed: int = typer.Option(0, "--seed", help="Seed of sensors, agents and camera."),
        fast: bool = typer.Option(
            False, "--fast", help="Skip rendering: write telemetry and ground truth only."
        ),
        scale: float = typer.Option(
            1.0, "--scale", help="Camera scale (1 = 1920x1080, 63 deg field of view)."
        ),
    ) -> None:
        """Simulate a flight and write flight.json, video.mp4, telemetry.csv, groundtruth/.

        Example:

          skyquery simulate --world examples/worlds/city_small.json \\
              --route examples/worlds/routes/survey_200m.json --minutes 2 --out flights/sim1
        """
        from skyquery.sim.drone import Route
        from skyquery.sim.scenario import ScenarioParams, run_flight
        from skyquery.sim.world import World, WorldParams

        w = World(WorldParams.from_json(world))
        r = Route.from_json(route)
        params = ScenarioParams(seed=seed, minutes=minutes, render=not fast, camera_scale=scale)
        with progress_bar() as bar:
            task = bar.add_task("simulating", total=None)

            def tick(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)

            res = run_flight(w, r, params, out, on_frame=tick)
        typer.echo(
            f"{res.out_dir}\t{res.n_frames} frames\t{len(res.telemetry)} telemetry rows\t"
            f"{res.n_object_rows} object rows"
        )
