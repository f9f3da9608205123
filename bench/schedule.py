"""Claim: ForecastRates needs at least 1.7x (aim 3x) fewer drones than TTLRates (paper §6.3).

Simulates 1 to 6 drones monitoring the city's parking under the four policies
(ForecastRates, TTLRates, PredictOnly, ConstRates), side by side on the same city and the
same seeds, and scores each objective (parked cars per cell, regions at least half open,
total cars) by its mean absolute error over the parking cells and time. The drone ratio
interpolates each policy's error-against-drones curve (see
``skyquery.experiments.scheduling.experiment``). The city is the real German parking
occupancy of March and April 2021 when the data are there, else the synthetic city (the
results say which).

Targets: the ratio per objective >= 1.7 (the issue's goal) and >= 3 (its aim); no flight
over the battery; a simulated week of the largest fleet (one simulation, timed whole; a
day in ``--quick``) in under 10 minutes.

Usage: ``python bench/schedule.py [--quick]``. ``--quick`` simulates 1, 2 and 4 drones for
a day and a half (half a day of warm-up); the full run simulates ``--drones`` (1, 2, 3, 4, 6)
for ``--weeks``. ``--deal`` picks how the parking city deals lots to cells (``clustered``,
the default, or the earlier ``bands``), ``--pooling`` and ``--bins`` SimpleGaussian's
pooling and time-of-day bins (``fallback`` and 24 are the engine's defaults).
``--settings tuned`` (the default) gives each objective its measured-best ForecastRates
settings (``cities.forecast_settings``: counts forecast by MeanRevert and routed by
SimpleGaussian with rate power 0.75, open by TwoState, total estimated by Arrivals and
routed by SimpleGaussian);
``--settings uniform`` is the earlier set-up, SimpleGaussian for every objective with
``--rate-power`` (default 1/3). ``--objectives`` and ``--policies`` run a subset, and
``--name`` names the results files, e.g. the 8.7-week run of docs/scheduling.md::

    python bench/schedule.py --weeks 8.7 --drones 1,2,4 --objectives counts,open \
        --policies ForecastRates,TTLRates,PredictOnly --name schedule_8w
    python bench/schedule.py --weeks 8.7 --drones 1,2,4 --objectives total \
        --policies ForecastRates,TTLRates,PredictOnly --name schedule_total_8w
    python bench/schedule.py --seed 1 --objectives total \
        --policies ForecastRates,TTLRates,PredictOnly --name schedule_total_seed1
    python bench/schedule.py --route-seed 1 --objectives total \
        --policies ForecastRates,TTLRates --name schedule_total_route1

``--seed`` picks the city (which lots go to which cells) and, unless ``--route-seed`` is
given, the routing's seed; a second routing seed on the same city measures how much of a
ratio is the routing's luck.

Routing takes 100 PyVRP iterations per take-off (``ScheduleParams.route_iterations``), so a
run gives the same numbers on a loaded or an idle machine.

Writes bench/results/schedule.json and schedule.png (``--name``: NAME.json, NAME.png).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rich.console import Console
from rich.table import Table

from _common import results_path, target, write_results
from skyquery.cli.progress import progress_bar
from skyquery.errors import ParamError
from skyquery.experiments.scheduling import (
    ExperimentParams,
    ScheduleParams,
    error_table,
    plot,
    run_experiment,
    simulate,
)
from skyquery.experiments.scheduling.cities import forecast_params, forecast_settings, load_city
from skyquery.experiments.scheduling.program import RATE_POWER

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "parking" / "germany_2021"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a reduced run (under two minutes)")
    ap.add_argument("--weeks", type=float, default=2.0, help="simulated weeks (full run)")
    ap.add_argument("--warmup-days", type=float, default=2.0, help="unscored days (full run)")
    ap.add_argument("--city", default="auto", help="parking, synthetic or auto")
    ap.add_argument("--data", type=Path, default=DATA, help="the parking data folder")
    ap.add_argument("--workers", type=int, default=len(os.sched_getaffinity(0)))
    ap.add_argument("--seed", type=int, default=0, help="the city's seed (and the routing's)")
    ap.add_argument(
        "--route-seed", type=int, default=None, help="the routing's seed (default: --seed)"
    )
    ap.add_argument("--drones", default="1,2,3,4,6", help="fleet sizes of the full run")
    ap.add_argument("--deal", default="clustered", help="clustered or bands (parking city)")
    ap.add_argument("--pooling", default="shrink", help="shrink or fallback (SimpleGaussian)")
    ap.add_argument("--bins", type=int, default=6, help="SimpleGaussian's bins per day")
    ap.add_argument("--rate-power", type=float, default=RATE_POWER, help="ForecastRates' power")
    ap.add_argument(
        "--settings",
        default="tuned",
        choices=("tuned", "uniform"),
        help="per-objective models (tuned) or SimpleGaussian everywhere (uniform)",
    )
    ap.add_argument(
        "--objectives", default="counts,open,total", help="objectives to simulate and score"
    )
    ap.add_argument(
        "--policies",
        default="ForecastRates,TTLRates,PredictOnly,ConstRates",
        help="policies to simulate (ForecastRates and TTLRates give the ratio)",
    )
    ap.add_argument("--name", default="schedule", help="results file name (bench/results/NAME.*)")
    args = ap.parse_args()

    if args.quick:
        drones, days, warmup_days = (1, 2, 4), 1.5, 0.5
    else:
        drones = tuple(int(k) for k in args.drones.split(","))
        days, warmup_days = 7.0 * args.weeks, args.warmup_days
    data = args.data if args.data.is_dir() else None
    truth = load_city(args.city, data_dir=data, days=days, seed=args.seed, deal=args.deal)
    model = forecast_params(truth, pooling=args.pooling, bins_per_day=args.bins)
    per_objective = forecast_settings(truth) if args.settings == "tuned" else ()
    sim = ScheduleParams(
        duration_s=days * 86400.0,
        warmup_s=warmup_days * 86400.0,
        seed=args.seed if args.route_seed is None else args.route_seed,
        model_params=model,
        rate_power=args.rate_power,
        per_objective=per_objective,
    )
    params = ExperimentParams(
        drones=drones,
        policies=tuple(x for x in args.policies.split(",") if x),
        objectives=tuple(x for x in args.objectives.split(",") if x),
        sim=sim,
        workers=args.workers,
    )

    t0 = time.perf_counter()
    with progress_bar() as bar:
        task = bar.add_task("simulating (days)", total=None)

        def tick(done_s: float, total_s: float) -> None:
            bar.update(task, completed=round(done_s / 86400, 1), total=round(total_s / 86400, 1))

        result = run_experiment(truth, params, tick)
    wall_s = time.perf_counter() - t0

    # One simulated week of the largest fleet under ForecastRates (counts), alone, timed
    # whole for the speed claim (--quick: one day, and the label says so).
    speed_days = 1.0 if args.quick else 7.0
    t1 = time.perf_counter()
    simulate(
        truth,
        ScheduleParams(
            n_drones=max(drones), rates="ForecastRates", estimates=("forecast",),
            objectives=("counts",), duration_s=speed_days * 86400.0, warmup_s=0.0,
            seed=args.seed,
            model_params=model, rate_power=args.rate_power, per_objective=per_objective,
        ),
    )  # fmt: skip
    speed_s = time.perf_counter() - t1
    speed_label = "week" if speed_days == 7.0 else "day"

    console = Console()
    console.print(error_table(result, "Scheduling: MAE per policy and fleet"))
    bands = Table(title="Visits per parking cell, by predictability band (0: most predictable)")
    bands.add_column("run")
    bands.add_column("fleet busy", justify="right")
    bands.add_column("visits per cell by band", justify="right")
    for key, f in sorted(result.flights.items()):
        per = f.get("visits_per_band")
        bands.add_row(
            key, f"{f['fly_fraction']:.2f}", " / ".join(f"{v:.1f}" for v in per) if per else "-"
        )
    console.print(bands)

    targets = []
    ratios = {}
    for obj in params.objectives:
        try:
            r = result.ratio(obj)
        except ParamError as e:  # --policies without ForecastRates or TTLRates
            console.print(f"{obj}: no drone ratio ({e})")
            continue
        ratios[obj] = r.to_dict()
        value = r.ratio if r.ratio == r.ratio else 0.0
        console.print(
            f"{obj}: drones TTLRates / ForecastRates = {value:.2f}x "
            f"(per fleet {', '.join('n/a' if x != x else f'{x:.2f}' for x in r.per_k)})"
        )
        targets.append(target(f"drone ratio vs TTLRates, {obj}", value, 1.7, "x", ">="))
        targets.append(target(f"drone ratio vs TTLRates, {obj} (aim)", value, 3.0, "x", ">="))
    over = max(f["max_over_battery_s"] for f in result.flights.values())
    targets.append(target("longest flight over the battery", max(over, 0.0), 0.0, "s", "<="))
    targets.append(
        target(
            f"one simulated {speed_label}, {max(drones)} drones, ForecastRates (counts)",
            speed_s,
            600.0 if speed_label == "week" else 600.0 / 7,
            "s",
        )
    )
    png = plot(result, results_path(args.name, ".png"))
    out = write_results(
        args.name,
        quick=args.quick,
        targets=targets,
        city=result.label,
        city_seed=args.seed,
        route_seed=sim.seed,
        deal=args.deal,
        rate_power=args.rate_power,
        settings=args.settings,
        retire_span_s=sim.retire_span_s,
        route_iterations=sim.route_iterations,
        route_time_limit_s=sim.time_limit_s,
        per_objective={
            o: {
                "model": f.model,
                "rate_power": f.rate_power,
                "prize": f.prize,
                "route_model": f.route_model,
                "source": f.source,
                "bins_per_day": getattr(f.model_params, "bins_per_day", None),
            }
            for o, f in per_objective
        },
        model={"pooling": model.pooling, "bins_per_day": model.bins_per_day, "tz": model.tz},
        load_average=os.getloadavg(),
        days=days,
        warmup_days=warmup_days,
        wall_s=wall_s,
        workers=args.workers,
        results=result.to_dict(),
        ratios=ratios,
    )
    for t in targets:
        console.print(f"{'met ' if t['met'] else 'MISS'} {t['name']}: {t['value']:.2f} {t['unit']}")
    console.print(f"wrote {out} and {png} in {wall_s:.0f} s")


if __name__ == "__main__":
    main()
