"""``skyquery simulate``: fly simulated drones over a world and write flight directories."""

from __future__ import annotations

from pathlib import Path

import typer

from skyquery.cli.progress import progress_bar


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
        minutes: float = typer.Option(2.0, "--minutes", help="Duration in minutes (0-1440]."),
        out: Path = typer.Option(
            ...,
            "--out",
            help="Folder to write: new or empty, or a previous simulate output with --force.",
        ),
        seed: int = typer.Option(0, "--seed", help="Seed of sensors, agents and camera (>= 0)."),
        drones: int = typer.Option(
            1, "--drones", help="Drones (1-100); more than one (or --route random) runs a fleet."
        ),
        fast: bool | None = typer.Option(
            None,
            "--fast/--render",
            help="Skip rendering (telemetry and ground truth only). Default: render, "
            "except fleets and runs over 30 minutes.",
        ),
        scale: float = typer.Option(
            1.0, "--scale", help="Camera scale, 0.05-2 (1 = 1920x1080, 63 deg field of view)."
        ),
        fps: float = typer.Option(30.0, "--fps", help="Video frame rate, 1-120 frames/s."),
        flight_id: str | None = typer.Option(
            None,
            "--flight-id",
            help="Flight id (a fleet: the prefix of its sortie ids). Default: derived from "
            "the inputs and --out, so that no two runs share one.",
        ),
        force: bool = typer.Option(
            False, "--force", help="Replace a previous simulate output at --out."
        ),
        gcps: int = typer.Option(
            0,
            "--gcps",
            help="Lay N ground control points (0-100) and write each flight's gcp_list.txt "
            "(OpenDroneMap's format, WGS84 UTM): true ground points, their pixels in the "
            "frames that see them.",
        ),
        gcp_noise_px: float = typer.Option(
            1.0, "--gcp-noise-px", help="Gaussian noise of the GCPs' marked pixels (px, 0-100)."
        ),
    ) -> None:
        """Simulate flights and write flight.json, video.mp4, telemetry.csv, groundtruth/, layers/.

        One drone writes one flight directory at OUT. A fleet (--drones N or --route
        random) writes OUT/world/ (the world's ground truth and layers, once),
        OUT/scenario.json and OUT/flights/<id>/ per sortie; each drone flies sorties of at
        most 25 minutes from the depot with 10 minutes on the pad between them. Nothing
        appears at OUT until the run is complete.

        Example:

        \b
          skyquery simulate --world examples/worlds/city_small.json --route examples/worlds/routes/survey_200m.json --minutes 2 --out flights/sim1
          skyquery simulate --world examples/worlds/city_small.json --route random --drones 3 --minutes 120 --out flights/fleet1
        """  # noqa: E501
        from skyquery.sim.fleet import FleetResult
        from skyquery.sim.simulate import SimulateParams
        from skyquery.sim.simulate import simulate as run

        p = SimulateParams(
            world=world,
            route=route,
            out=out,
            minutes=minutes,
            seed=seed,
            drones=drones,
            fast=fast,
            scale=scale,
            fps=fps,
            flight_id=flight_id,
            force=force,
            gcps=gcps,
            gcp_noise_px=gcp_noise_px,
        )
        with progress_bar() as bar:
            task = bar.add_task("simulating fleet" if p.fleet else "simulating", total=None)

            def tick(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)

            res = run(p, on_progress=tick)
        if isinstance(res, FleetResult):
            for f in res.flights:
                typer.echo(f"{f.out_dir}\t{f.n_frames} frames\t{f.start_t:.3f}\t{f.end_t:.3f}")
            return
        typer.echo(
            f"{res.out_dir}\t{res.flight_id}\t{res.n_frames} frames\t"
            f"{len(res.telemetry)} telemetry rows\t{res.n_object_rows} object rows"
        )
