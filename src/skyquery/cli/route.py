"""``skyquery route``: solve an orienteering instance or a SkyQuery routing problem."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer

from skyquery.errors import ParamError
from skyquery.routing.backends import BACKENDS, DEFAULT_SOLVER


def solver_help() -> str:
    """The ``--solver`` help: every back end of the table, with its one-line doc."""
    return "; ".join(f"{name} = {entry.doc}" for name, entry in BACKENDS.items()) + "."


def register(app: typer.Typer) -> None:
    """Add the ``route`` command to ``app``."""

    @app.command("route")
    def route(
        instance: Path | None = typer.Option(
            None,
            "--instance",
            help="A Chao TOP (n/m/tmax header) or Tsiligirides (Tmax P header) file.",
        ),
        problem: Path | None = typer.Option(
            None,
            "--problem",
            help="A problem JSON file (format: python -m pydoc skyquery.routing.problem).",
        ),
        solver: str = typer.Option(DEFAULT_SOLVER, "--solver", help=solver_help()),
        time_limit: float = typer.Option(1.0, "--time-limit", help="Search budget, seconds."),
        seed: int = typer.Option(0, "--seed", help="Random seed of the search."),
        anchor: str | None = typer.Option(
            None, "--anchor", help="With --routes-out: the region anchor LON,LAT of the problem."
        ),
        alt_m: float = typer.Option(60.0, "--alt", help="With --routes-out: survey height, m."),
        routes_out: Path | None = typer.Option(
            None,
            "--routes-out",
            help="With --problem: write one route file per drone here (skyquery fly reads it).",
        ),
    ) -> None:
        """Route drones to collect the most prize within their batteries; prints JSON.

        For an instance, routes are node indices (row numbers of the file, start and
        end included) and the score is the sum of visited scores. For a problem, routes
        are the cell ids each drone visits, in order, from its position to the depot.

        Example:

          skyquery route --instance p2.3.h.txt --solver pyvrp --time-limit 1.5

          skyquery route --problem examples/problems/parking_three_drones.json --solver ortools

          skyquery route --problem examples/problems/parking_three_drones.json --anchor -83.538,41.653 --alt 40 --routes-out routes/
        """  # noqa: E501
        from skyquery.routing import RoutingProblem, read_instance, solve

        if routes_out is not None and (problem is None or anchor is None):
            raise ParamError("expected --routes-out with --problem and --anchor LON,LAT")
        if (instance is None) == (problem is None):
            raise ParamError(
                "expected exactly one of --instance FILE or --problem FILE, got "
                + ("both" if instance is not None else "neither")
            )
        out: dict[str, Any]
        if instance is not None:
            inst = read_instance(instance)
            prob = inst.to_problem()
            plan = solve(prob, solver, time_limit, seed=seed)
            out = {
                "instance": inst.name,
                "format": inst.format,
                "solver": plan.solver,
                "score": plan.score,
                "routes": inst.paths(plan, prob),
                "lengths": [r.duration_s for r in plan.routes],
                "tmax": inst.tmax,
            }
        else:
            prob = RoutingProblem.from_json(Path(str(problem)))
            plan = solve(prob, solver, time_limit, seed=seed)
            ids = prob.cells.ids
            if routes_out is not None:
                _write_route_files(prob, plan, routes_out, anchor, alt_m)
            out = {
                "problem": str(problem),
                "solver": plan.solver,
                "score": plan.score,
                "routes": [[int(i) for i in ids[r.cells]] for r in plan.routes],
                "drones": [prob.drones[r.drone].name for r in plan.routes],
                "durations_s": [r.duration_s for r in plan.routes],
            }
        out["solve_time_s"] = plan.solve_time_s
        out["repaired"] = plan.repaired
        out["reason"] = plan.reason
        typer.echo(json.dumps(out))


def _write_route_files(
    prob: Any, plan: Any, routes_out: Path, anchor: str | None, alt_m: float
) -> None:
    """One route file per drone with cells (the fleet's format, :mod:`skyquery.fleet.routefile`)."""
    from skyquery.fleet.routefile import parse_lonlat, plan_from_cells, write_route_file
    from skyquery.geo.crs import Region

    lon, lat = parse_lonlat(str(anchor), "--anchor")
    region = Region("route", lon, lat)
    c = prob.cells
    for r in plan.routes:
        if len(r.cells) == 0:
            continue
        d = prob.drones[r.drone]
        fp = plan_from_cells(
            d.name,
            region,
            alt_m,
            d.speed_mps,
            prob.depot_xy_m,
            [(float(c.x_m[i]), float(c.y_m[i])) for i in r.cells],
            [int(c.ids[i]) for i in r.cells],
            [float(c.dwell_s[i]) for i in r.cells],
        )
        write_route_file(fp, routes_out / f"{d.name}.json")
