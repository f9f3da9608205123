"""``skyquery simulate``: fly simulated drones over a world and write flight directories."""

from __future__ import annotations

from pathlib import Path

import typer

from skyquery.cli.progress import progress_bar

#: Runs longer than this (minutes) default to fast mode.
LONG_RUN_MIN = 30.0


def register(app: typer.Typer) -> None:
    """Add the ``simulate`` command to ``app``."""

    @app.command("simulate")
    def simulate(
        world: Path = typer.Option(
            ..., "--world", help="World file, JSON or TOML (procedural or orthophoto)."
        ),
        route: str = typer.Option(
            ...,
            "--route",
            help="Route file, JSON or TOML ({'waypoints_m': ...}), or 'random' for random "
            "visits over the world from the depot.",
        ),
        minutes: float = typer.Option(2.0, "--minutes", help="Duration in minutes."),
        out: Path = typer.Option(..., "--out", help="Folder to write."),
        seed: int = typer.Option(0, "--seed", help="Seed of sensors, agents and camera."),
        drones: int = typer.Option(
            1, "--drones", help="Drones; more than one (or --route random) runs a fleet."
        ),
        fast: bool | None = typer.Option(
            None,
            "--fast/--render",
            help="Skip rendering (telemetry and ground truth only). Default: render, "
            f"except fleets and runs over {LONG_RUN_MIN:g} minutes.",
        ),
        scale: float = typer.Option(
            1.0, "--scale", help="Camera scale (1 = 1920x1080, 63 deg field of view)."
        ),
    ) -> None:
        """Simulate flights and write flight.json, video.mp4, telemetry.csv, groundtruth/.

        One drone writes one flight directory at OUT. A fleet (--drones N or --route
        random) writes OUT/world/ (the world's ground truth, once), OUT/scenario.json and
        OUT/flights/<id>/ per sortie; each drone flies sorties of at most 25 minutes from
        the depot with 10 minutes on the pad between them.

        Example:

          skyquery simulate --world examples/worlds/city_small.json \\
              --route examples/worlds/routes/survey_200m.json --minutes 2 --out flights/sim1

          skyquery simulate --world examples/worlds/city_small.json --route random \\
              --drones 3 --minutes 120 --out flights/fleet1
        """
        from skyquery.errors import ParamError
        from skyquery.sim.drone import Route
        from skyquery.sim.fleet import FleetParams, RandomVisits, run_fleet
        from skyquery.sim.scenario import ScenarioParams, run_flight
        from skyquery.sim.worldfile import load_world

        w = load_world(world)
        fleet = drones > 1 or route == "random"
        render = not fast if fast is not None else not (fleet or minutes > LONG_RUN_MIN)
        if fleet:
            if drones < 1:
                raise ParamError(f"--drones must be at least 1, got {drones}")
            source = (
                RandomVisits(w.bounds_m, seed=seed)
                if route == "random"
                else [Route.from_file(route)]
            )
            fp = FleetParams(
                seed=seed, n_drones=drones, hours=minutes / 60.0, render=render, camera_scale=scale
            )
            with progress_bar() as bar:
                task = bar.add_task("simulating fleet", total=None)

                def tick_flight(done: int, total: int) -> None:
                    bar.update(task, completed=done, total=total)

                fres = run_fleet(w, source, fp, out, on_flight=tick_flight)
            for f in fres.flights:
                typer.echo(f"{f.out_dir}\t{f.n_frames} frames\t{f.start_t:.3f}\t{f.end_t:.3f}")
            return
        r = Route.from_file(route)
        params = ScenarioParams(seed=seed, minutes=minutes, render=render, camera_scale=scale)
        with progress_bar() as bar:
            task = bar.add_task("simulating", total=None)

            def tick(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)

            res = run_flight(w, r, params, out, on_frame=tick)
        typer.echo(
            f"{res.out_dir}\t{res.n_frames} frames\t{len(res.telemetry)} telemetry rows\t"
            f"{res.n_object_rows} object rows"
        )
