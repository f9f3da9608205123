"""``skyquery fly``: fly one route file on one vehicle over MAVLink, write its flight."""

from __future__ import annotations

import json
from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    """Add the ``fly`` command to ``app``."""

    @app.command("fly")
    def fly(
        connect: str = typer.Option(
            ...,
            "--connect",
            help="The vehicle: udp:127.0.0.1:14550 (listen), tcp:HOST:5760, /dev/ttyUSB0,57600.",
        ),
        route: Path = typer.Option(..., "--route", help="A route file (route --routes-out)."),
        out: Path = typer.Option(..., "--out", help="Flight directory to write (new or empty)."),
        pad: str | None = typer.Option(
            None, "--pad", help="The landing pad as LON,LAT. Default: the route's depot."
        ),
        speedup: float = typer.Option(
            1.0,
            "--speedup",
            help="The vehicle's clock speed-up (vehicle-sim --speedup; 1 real).",
        ),
        link_lost_s: float = typer.Option(
            5.0, "--link-lost-s", help="Silence (s) after which the link counts as lost."
        ),
        events_json: bool = typer.Option(
            False, "--json", help="Print each mission event as one JSON line."
        ),
    ) -> None:
        """Fly one mission: preflight, takeoff, the route, return, land, charge, upload.

        Prints each state change as it happens, then the flight directory. A failed
        mission (geofence, upload, link) is one error line and exit code 2.

        Example:

        \b
          skyquery vehicle-sim --instance 0 --home -83.538,41.653 --speedup 10 &
          skyquery fly --connect tcp:127.0.0.1:5760 --route routes/pad-1.json --speedup 10 --out flights/pad-1
        """  # noqa: E501
        from skyquery.fleet.fleet_run import fly_one
        from skyquery.fleet.mission import MissionEvent, MissionParams
        from skyquery.fleet.routefile import parse_lonlat, read_route_file

        plan = read_route_file(route)
        pad_ll = parse_lonlat(pad, "--pad") if pad is not None else None
        mp = MissionParams(link_lost_s=link_lost_s)

        def show(ev: MissionEvent) -> None:
            if events_json:
                typer.echo(json.dumps(ev.to_dict()))
            else:
                typer.echo(f"{ev.drone}\t{ev.state}\t{ev.reason}", err=True)

        res = fly_one(connect, plan, out, pad=pad_ll, speedup=speedup, mission=mp, on_event=show)
        typer.echo(str(res.flight_dir))
