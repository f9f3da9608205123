"""``skyquery vehicle-sim``: one simulated multicopter on ArduPilot SITL's ports."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    """Add the ``vehicle-sim`` command to ``app``."""

    @app.command("vehicle-sim")
    def vehicle_sim(
        instance: int = typer.Option(
            0, "--instance", help="SITL instance I: TCP 5760+10I, sends UDP to 14550+10I."
        ),
        home: str = typer.Option(..., "--home", help="Where it stands, LON,LAT (degrees)."),
        speedup: float = typer.Option(1.0, "--speedup", help="Clock speed-up (1 = real time)."),
        seed: int = typer.Option(0, "--seed", help="Seed of GPS error and gusts (>= 0)."),
        gps_error_m: float = typer.Option(1.5, "--gps-error", help="GPS error, RMS metres."),
        wind: str = typer.Option("0,0", "--wind", help="Mean wind EAST,NORTH in m/s."),
        gust_mps: float = typer.Option(0.0, "--gust", help="Gust standard deviation, m/s."),
        battery_pct: float = typer.Option(100.0, "--battery", help="Charge at start, %."),
        gcs_host: str = typer.Option(
            "127.0.0.1", "--gcs-host", help="Where the UDP stream goes (the ground station)."
        ),
        minutes: float | None = typer.Option(
            None, "--minutes", help="Stop after this many wall minutes (default: run until Ctrl-C)."
        ),
    ) -> None:
        """Run a simulated ArduCopter-like vehicle that QGroundControl, MAVProxy or skyquery fly can fly.

        Example:

        \b
          skyquery vehicle-sim --instance 0 --home -83.538,41.653 --speedup 10
          mavproxy.py --master=tcp:127.0.0.1:5760      # or QGroundControl on UDP 14550
        """  # noqa: E501
        from skyquery.fleet.vehicle_sim import run_vehicle_sim

        run_vehicle_sim(
            instance=instance,
            home=home,
            speedup=speedup,
            seed=seed,
            gps_error_m=gps_error_m,
            wind=wind,
            gust_mps=gust_mps,
            battery_pct=battery_pct,
            gcs_host=gcs_host,
            minutes=minutes,
            announce=typer.echo,
        )
