"""``skyquery schedule-sim``: the city-scale scheduling simulation of the paper (§6.3)."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import typer

from skyquery.errors import ParamError
from skyquery.units import DAY_S, WEEK_S


def parse_drones(text: str) -> tuple[int, ...]:
    """Fleet sizes from ``"3"``, ``"1..6"`` or ``"1,2,4"``.

    Examples
    --------
    >>> parse_drones("1..3"), parse_drones("2,4"), parse_drones("5")
    ((1, 2, 3), (2, 4), (5,))
    """
    from skyquery.experiments.scheduling.checks import MAX_FLEET

    s = text.strip()
    m = re.fullmatch(r"(\d+)\s*\.\.\s*(\d+)", s)
    if m:
        lo, hi = int(m.group(1)), int(m.group(2))
        if lo < 1 or hi < lo:
            raise ParamError(f"--drones expects a range like 1..6 with 1 <= lo <= hi, got {text!r}")
        sizes = tuple(range(lo, min(hi, MAX_FLEET + 1) + 1))
    else:
        parts = [p.strip() for p in s.split(",")]
        if not parts or not all(p.isdigit() and int(p) >= 1 for p in parts):
            raise ParamError(
                f"--drones expects N, LO..HI or a list like 1,2,4 (N >= 1), got {text!r}"
            )
        sizes = tuple(int(p) for p in parts)
    if max(sizes) > MAX_FLEET:
        raise ParamError(f"--drones expects fleets of at most {MAX_FLEET}, got {text!r}")
    return sizes


def register(app: typer.Typer) -> None:
    """Add the ``schedule-sim`` command to ``app``."""

    @app.command("schedule-sim")
    def schedule_sim(
        drones: str = typer.Option(
            "1..6", "--drones", help="Fleet sizes: N, LO..HI or 1,2,4 (the paper: 1..6)."
        ),
        weeks: float = typer.Option(
            1.0, "--weeks", help="Simulated weeks (at most the data: 8.71 for the parking data)."
        ),
        policy: list[str] = typer.Option(
            [],
            "--policy",
            help="ForecastRates, TTLRates, PredictOnly or ConstRates (repeat; default all).",
        ),
        city: str = typer.Option(
            "auto", "--city", help="parking (real occupancy), synthetic, or auto."
        ),
        data: Path | None = typer.Option(
            None,
            "--data",
            help="The parking data folder (default: $SKYQUERY_SHARED_DATA/parking/germany_2021).",
        ),
        out: Path = typer.Option(Path("schedule-out"), "--out", help="Folder for JSON + PNG."),
        warmup_days: float = typer.Option(
            1.0, "--warmup-days", help="Initial days not scored (the models learn online)."
        ),
        workers: int = typer.Option(1, "--workers", help="Processes to run simulations in."),
        time_limit: float = typer.Option(
            1.0,
            "--time-limit",
            help="Routing wall-clock budget per take-off, seconds (a cap when "
            "--route-iterations is set).",
        ),
        route_iterations: int = typer.Option(
            100,
            "--route-iterations",
            help="PyVRP iterations per take-off (reproducible on any load; about 0.05 s "
            "unloaded); 0: the wall-clock budget alone.",
        ),
        seed: int = typer.Option(0, "--seed", help="Seed of the city and the routing."),
        deal: str = typer.Option(
            "clustered", "--deal", help="How lots go to cells: clustered or bands."
        ),
        pooling: str = typer.Option(
            "shrink", "--pooling", help="SimpleGaussian's pooling: shrink or fallback."
        ),
        bins: int = typer.Option(6, "--bins", help="SimpleGaussian's time-of-day bins per day."),
        rate_power: float = typer.Option(
            1.0 / 3.0, "--rate-power", help="ForecastRates' rate is variance/h to this power."
        ),
        settings: str = typer.Option(
            "tuned",
            "--settings",
            help="ForecastRates per objective: tuned (the measured best models and powers; "
            "--pooling/--bins/--rate-power then apply to no objective) or uniform "
            "(SimpleGaussian everywhere, with those options).",
        ),
    ) -> None:
        """Simulate fleets of drones monitoring parking under each scheduling policy.

        The paper flies 1 to 6 drones (the default); larger fleets run too, up to one
        drone per cell with parking, at a cost that grows with the fleet.

        Drones fly a 512 m grid at 40 mph with a one-hour battery and a 256 m camera,
        recharging 30 min at the central depot; each take-off is routed on the current
        priorities of the policy. Prints the error of each objective (parked cars, open
        regions, total cars) per policy and fleet size, and the drone ratio of
        ForecastRates over TTLRates; writes schedule.json and schedule.png to --out.

        Example:

          skyquery schedule-sim --drones 1..6 --weeks 1 --out schedule-out

          skyquery schedule-sim --drones 1,2,4 --weeks 0.5 --policy ForecastRates --policy TTLRates

          skyquery schedule-sim --drones 1,2 --weeks 1 --settings uniform --bins 24
        """
        from rich.console import Console

        from skyquery.cli.progress import progress_bar
        from skyquery.experiments.scheduling import (
            POLICIES,
            ExperimentParams,
            ScheduleParams,
            error_table,
            plot,
            run_experiment,
        )
        from skyquery.experiments.scheduling.checks import check_city, check_options
        from skyquery.experiments.scheduling.cities import (
            forecast_params,
            forecast_settings,
            load_city,
        )

        fleets = parse_drones(drones)
        canon = {p.lower(): p for p in POLICIES}
        chosen = []
        for item in policy:
            for name in item.split(","):
                if name.strip().lower() not in canon:
                    raise ParamError(f"--policy expects one of {', '.join(POLICIES)}, got {name!r}")
                chosen.append(canon[name.strip().lower()])
        check_options(weeks, warmup_days, out)
        if route_iterations < 0:
            raise ParamError(f"--route-iterations expects an integer >= 0, got {route_iterations}")
        if settings not in ("tuned", "uniform"):
            raise ParamError(f"--settings expects tuned or uniform, got {settings!r}")
        truth = load_city(city, data_dir=data, days=7.0 * weeks, seed=seed, deal=deal)
        check_city(truth, weeks, fleets)
        params = ExperimentParams(
            drones=fleets,
            policies=tuple(dict.fromkeys(chosen)) or POLICIES,
            workers=workers,
            sim=ScheduleParams(
                duration_s=weeks * WEEK_S,
                warmup_s=warmup_days * DAY_S,
                time_limit_s=time_limit,
                route_iterations=route_iterations if route_iterations > 0 else None,
                seed=seed,
                model_params=forecast_params(truth, pooling=pooling, bins_per_day=bins),
                rate_power=rate_power,
                per_objective=forecast_settings(truth) if settings == "tuned" else (),
            ),
        )
        with progress_bar() as bar:
            task = bar.add_task("simulating (days)", total=None)

            def tick(done_s: float, total_s: float) -> None:
                bar.update(
                    task, completed=round(done_s / DAY_S, 1), total=round(total_s / DAY_S, 1)
                )

            result = run_experiment(truth, params, tick)
        out.mkdir(parents=True, exist_ok=True)
        doc: dict[str, Any] = {"weeks": weeks, "seed": seed, "deal": deal}
        doc.update(settings=settings, pooling=pooling, bins=bins, rate_power=rate_power)
        doc.update(result.to_dict())
        (out / "schedule.json").write_text(json.dumps(doc, indent=2) + "\n")
        plot(result, out / "schedule.png")

        console = Console()
        console.print(error_table(result, "schedule-sim: mean absolute error"))
        for obj, r in doc.get("ratios", {}).items():
            ratio = "n/a" if r["ratio"] is None else f"{r['ratio']:.2f}x"
            console.print(f"drones TTLRates / ForecastRates, {obj}: {ratio}")
        console.print(f"wrote {out / 'schedule.json'} and {out / 'schedule.png'}")
