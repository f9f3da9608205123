"""Claim: ForecastRates needs fewer drones than TTLRates (paper §6.3), on held-out data.

Simulates fleets of drones monitoring the city's parking under the policies
(ForecastRates, TTLRates, TTLRates-retire, PredictOnly, ConstRates), side by side on the same
city and the same seeds, and scores each objective (parked cars per cell, regions at least
half open, total cars) by its mean absolute error over the parking cells and time. The
drone ratio interpolates each policy's error-against-drones curve, both curves made monotone
by the same running minimum (``skyquery.experiments.scheduling.experiment``); a fleet of
``1/m`` is one drone flying one sortie in ``m`` (time-sharing), so that the curves extend
below one drone and the ratio is interpolated on both sides. Ratios are measured, or only
bounds (quoted apart, and not in the median).

The split (``skyquery.experiments.scheduling.split``), fixed before any tuning: the car parks
are halved by a hash of their id, and time by month. ``heldout`` (the headline) is the
report half of the car parks in April 2021 on a fresh city seed and routing seed; ``tune``
is the other half in March 2021 on the seeds the settings were tuned on. The settings
themselves were chosen before the split, on all car parks over March and April (seed 0), so
only a re-tuning on the tune split makes the held-out split fully clean (docs/scheduling.md).

Targets (held-out split): the ratio against the paper's TTLRates >= 1.7 for counts and open
and >= 1.5 for the total, >= 1.4 for each against TTLRates with the same 12 h retirement
span as ForecastRates (TTLRates-retire), and the aim 3; no flight over the battery; a
simulated week of the largest fleet (one simulation, timed whole; a day in ``--quick``) in
under 10 minutes.

Checkpoints: each finished (policy, fleet, seed, split) run is written to
``bench/results/schedule_ckpt/NAME/SPLIT/`` (``--checkpoint``); rerunning the same command
skips the finished runs, so a long run can be stopped and carried on. ``--stop-at HH:MM``
(UTC) starts no run after that time and writes the results of the runs done, marked
``partial``; ``--report-only`` simulates nothing and writes what the checkpoints hold.
Runs go policy by policy (``--order policy``: every fleet of TTLRates, then of
ForecastRates on counts, open, total, then TTLRates-retire), so that a stopped run has
whole curves for the first objectives.

Usage: ``python bench/schedule.py [--quick]``. ``--quick`` simulates 1/2, 1 and 2 drones
for a day and a half (half a day of warm-up); the full run simulates ``--drones``
(1/4, 1/2, 1, 2, 3: each split holds half the car parks, so these are the full
city's 1/2 to 6) for ``--weeks`` (2).
``--split`` runs ``heldout`` and ``tune`` (``both``, the default), one of them, or ``all``
(every car park from 1 March, ``--seed``: the set-up before issue 22). ``--deal``,
``--pooling``, ``--bins``, ``--settings``, ``--rate-power``, ``--objectives``,
``--policies`` and ``--name`` are as before (docs/scheduling.md)::

    python bench/schedule.py --split both --name schedule
    python bench/schedule.py --split all --weeks 8.7 --drones 1,2,4 --objectives total \\
        --policies ForecastRates,TTLRates,PredictOnly --name schedule_total_8w

Routing takes 100 PyVRP iterations per take-off (``ScheduleParams.route_iterations``), so a
run gives the same numbers on a loaded or an idle machine.

Writes bench/results/NAME.json, NAME.png (the held-out split, or the one split run) and
NAME_tune.png.
"""

from __future__ import annotations

import argparse
import calendar
import os
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rich.console import Console
from rich.table import Table

from _common import RESULTS_DIR, results_path, target, write_results
from skyquery.cli.progress import progress_bar
from skyquery.errors import ParamError
from skyquery.experiments.scheduling import (
    ExperimentParams,
    ExperimentResult,
    ScheduleParams,
    error_table,
    plot,
    run_experiment,
    simulate,
)
from skyquery.experiments.scheduling.cities import forecast_params, forecast_settings, load_city
from skyquery.experiments.scheduling.experiment import (
    BASELINES,
    MONOTONE_NOTE,
    fleet_parts,
    jobs,
)
from skyquery.experiments.scheduling.program import RATE_POWER, TTL_RETIRE
from skyquery.experiments.scheduling.split import SPLITS, Split

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "parking" / "germany_2021"
#: Goals of the held-out split: (baseline, objective) -> the least drone ratio.
GOALS: dict[tuple[str, str], float] = {
    ("TTLRates", "counts"): 1.7,
    ("TTLRates", "open"): 1.7,
    ("TTLRates", "total"): 1.5,
    (TTL_RETIRE, "counts"): 1.4,
    (TTL_RETIRE, "open"): 1.4,
    (TTL_RETIRE, "total"): 1.4,
}
#: The issue's aim against either baseline.
AIM = 3.0


def parse_fleets(text: str) -> tuple[float, ...]:
    """``--drones``: a comma list of whole fleets and fractions (``1/4``, ``0.5``, ``2``)."""
    out: list[float] = []
    for item in text.split(","):
        item = item.strip()
        try:
            num, _, den = item.partition("/")
            k = float(num) / float(den) if den else float(num)
        except ValueError:
            raise ParamError(f"--drones expects a list like 1/4,1/2,1,2, got {text!r}") from None
        fleet_parts(k)
        out.append(int(k) if k >= 1 else k)
    return tuple(out)


def stop_time(hhmm: str | None) -> float | None:
    """``--stop-at HH:MM`` (UTC, today; tomorrow if already past) as a ``time.time()``."""
    if hhmm is None:
        return None
    try:
        h, m = (int(x) for x in hhmm.split(":"))
    except ValueError:
        raise ParamError(f"--stop-at expects HH:MM (UTC), got {hhmm!r}") from None
    if not (0 <= h < 24 and 0 <= m < 60):
        raise ParamError(f"--stop-at expects HH:MM (UTC), got {hhmm!r}")
    now = time.gmtime()
    at = calendar.timegm((now.tm_year, now.tm_mon, now.tm_mday, h, m, 0, 0, 0, 0))
    return float(at if at > time.time() else at + 86400)


def _rel(path: Path) -> str:
    """A path relative to the repository where it lies inside it."""
    return path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else str(path)


def run_split(
    args: argparse.Namespace,
    split: Split | None,
    drones: tuple[float, ...],
    days: float,
    warmup_days: float,
    stop_at_s: float | None,
) -> tuple[ExperimentResult, dict[str, Any], Any]:
    """One split's experiment: its city, its runs (from the checkpoints where done)."""
    data = args.data if args.data.is_dir() else None
    city_seed = args.seed if split is None else split.city_seed
    if split is not None:
        route_seed = split.route_seed
    else:
        route_seed = args.seed if args.route_seed is None else args.route_seed
    truth = load_city(
        args.city, data_dir=data, days=days, seed=city_seed, deal=args.deal, split=split
    )
    model = forecast_params(truth, pooling=args.pooling, bins_per_day=args.bins)
    per_objective = forecast_settings(truth) if args.settings == "tuned" else ()
    sim = ScheduleParams(
        duration_s=days * 86400.0,
        warmup_s=warmup_days * 86400.0,
        seed=route_seed,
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
    tag = "all" if split is None else split.name
    folder = None if args.no_checkpoint else args.checkpoint / args.name / tag
    t0 = time.perf_counter()
    with progress_bar() as bar:
        task = bar.add_task(f"{tag}: simulating (days)", total=None)

        def tick(done_s: float, total_s: float) -> None:
            bar.update(task, completed=round(done_s / 86400, 1), total=round(total_s / 86400, 1))

        result = run_experiment(
            truth, params, tick, checkpoint=folder, stop_at_s=stop_at_s, order=args.order
        )
    info: dict[str, Any] = {
        "split": None if split is None else split.to_dict(),
        "city": result.label,
        "parking_cells": len(truth.cell_ids),
        "start_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(truth.start_s)),
        "city_seed": city_seed,
        "route_seed": route_seed,
        "jobs": len(jobs(params)),
        "jobs_done": len(jobs(params)) - len(result.missing),
        "complete": not result.missing,
        "wall_s_this_call": time.perf_counter() - t0,
        "checkpoint": None if folder is None else _rel(folder),
        "per_objective": {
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
        "model": {"pooling": model.pooling, "bins_per_day": model.bins_per_day, "tz": model.tz},
        "retire_span_s": sim.retire_span_s,
        "route_iterations": sim.route_iterations,
    }
    return result, info, (truth, sim)


def ratio_lines(console: Console, tag: str, result: ExperimentResult) -> dict[str, Any]:
    """Print and return the ratios of one split against each baseline run."""
    out: dict[str, Any] = {}
    for base, per in result.ratios().items():
        out[base] = {}
        for obj, r in per.items():
            out[base][obj] = r.to_dict()
            d = r.to_dict()
            measured = ", ".join(f"{k}: {v:.2f}" for k, v in d["measured"].items()) or "none"
            bounds = [f"{k}: >= {v:.2f}" for k, v in d["lower_bounds"].items()]
            bounds += [f"{k}: <= {v:.2f}" for k, v in d["upper_bounds"].items()]
            value = "n/a" if d["ratio"] is None else f"{d['ratio']:.2f}x"
            console.print(
                f"{tag} {obj}: drones {base} / ForecastRates = {value} (measured {measured}"
                f"{'; bounds ' + ', '.join(bounds) if bounds else ''})"
            )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a reduced run (minutes)")
    ap.add_argument("--split", default="both", choices=("both", "heldout", "tune", "all"))
    ap.add_argument("--weeks", type=float, default=2.0, help="simulated weeks (full run)")
    ap.add_argument("--warmup-days", type=float, default=2.0, help="unscored days (full run)")
    ap.add_argument("--city", default="auto", help="parking, synthetic or auto")
    ap.add_argument("--data", type=Path, default=DATA, help="the parking data folder")
    ap.add_argument("--workers", type=int, default=len(os.sched_getaffinity(0)))
    ap.add_argument("--seed", type=int, default=0, help="--split all: the city's seed")
    ap.add_argument("--route-seed", type=int, default=None, help="--split all: routing seed")
    ap.add_argument("--drones", default="1/4,1/2,1,2,3", help="fleet sizes of the full run")
    ap.add_argument("--deal", default="clustered", help="clustered or bands (parking city)")
    ap.add_argument("--pooling", default="shrink", help="shrink or fallback (SimpleGaussian)")
    ap.add_argument("--bins", type=int, default=6, help="SimpleGaussian's bins per day")
    ap.add_argument("--rate-power", type=float, default=RATE_POWER, help="ForecastRates' power")
    ap.add_argument("--settings", default="tuned", choices=("tuned", "uniform"))
    ap.add_argument("--objectives", default="counts,open,total")
    ap.add_argument("--policies", default=f"ForecastRates,TTLRates,{TTL_RETIRE},PredictOnly")
    ap.add_argument("--name", default="schedule", help="results file name (bench/results/NAME.*)")
    ap.add_argument("--checkpoint", type=Path, default=RESULTS_DIR / "schedule_ckpt")
    ap.add_argument("--no-checkpoint", action="store_true", help="neither read nor write them")
    ap.add_argument("--stop-at", default=None, help="HH:MM UTC: start no run after it")
    ap.add_argument("--report-only", action="store_true", help="simulate nothing")
    ap.add_argument("--skip-speed", action="store_true", help="leave out the speed target")
    ap.add_argument(
        "--order",
        default="policy",
        choices=("policy", "fleet"),
        help="policy: every fleet of TTLRates, then of ForecastRates:counts, ... (a stopped "
        "run has whole curves for the first objectives); fleet: smallest fleet first",
    )
    args = ap.parse_args()
    try:
        stop_at_s = 0.0 if args.report_only else stop_time(args.stop_at)
        if args.quick:
            drones, days, warmup_days = (0.5, 1, 2), 1.5, 0.5
        else:
            drones = parse_fleets(args.drones)
            days, warmup_days = 7.0 * args.weeks, args.warmup_days
    except ParamError as e:
        sys.exit(f"error: {e}")
    if args.city == "synthetic" and args.split != "all":
        sys.exit("error: expected --split all with --city synthetic (a split needs car parks)")
    if args.split == "all" and args.city == "auto" and not args.data.is_dir():
        args.city = "synthetic"
    elif args.city == "auto" and not args.data.is_dir():
        sys.exit(f"error: expected the parking data at {args.data} for the split, found none")
    names = {
        "both": ("heldout", "tune"),
        "heldout": ("heldout",),
        "tune": ("tune",),
        "all": ("all",),
    }[args.split]

    console = Console()
    t0 = time.perf_counter()
    splits: dict[str, Any] = {}
    results: dict[str, ExperimentResult] = {}
    speed_setup = None
    for tag in names:
        split = None if tag == "all" else SPLITS[tag]
        result, info, setup = run_split(args, split, drones, days, warmup_days, stop_at_s)
        speed_setup = speed_setup or setup
        results[tag] = result
        console.print(error_table(result, f"Scheduling, {tag}: MAE per policy and fleet"))
        busy = Table(title=f"{tag}: how busy each run's fleet was")
        busy.add_column("run")
        busy.add_column("fleet busy", justify="right")
        busy.add_column("flights", justify="right")
        for key, f in sorted(result.flights.items()):
            busy.add_row(key, f"{f['fly_fraction']:.2f}", f"{f['flights']:.0f}")
        console.print(busy)
        info["ratios"] = ratio_lines(console, tag, result)
        info["results"] = result.to_dict()
        splits[tag] = info
    wall_s = time.perf_counter() - t0
    head = names[0]
    complete = all(s["complete"] for s in splits.values())

    targets = []
    mark = "" if complete else " [partial run]"
    for (base, obj), goal in GOALS.items():
        r = splits[head]["ratios"].get(base, {}).get(obj)
        if r is None:
            continue
        value = r["ratio"] if r["ratio"] is not None else 0.0
        targets.append(
            target(f"{head}: drone ratio vs {base}, {obj}{mark}", value, goal, "x", ">=")
        )
        targets.append(
            target(f"{head}: drone ratio vs {base}, {obj} (aim){mark}", value, AIM, "x", ">=")
        )
    overs = [f["max_over_battery_s"] for r in results.values() for f in r.flights.values()]
    if overs:
        targets.append(target("longest flight over the battery", max(max(overs), 0.0), 0.0, "s"))
    # One simulated week of the largest fleet under ForecastRates (counts), alone, timed
    # whole for the speed claim (--quick: one day, and the label says so). Only once every
    # run is done: a partial run leaves its time to the runs.
    speed: dict[str, Any] | None = None
    if complete and speed_setup is not None and not args.skip_speed:
        truth, sim = speed_setup
        speed_days = 1.0 if args.quick else 7.0
        n, every = fleet_parts(max(drones))
        t1 = time.perf_counter()
        simulate(
            truth,
            ScheduleParams(
                **{
                    **sim.__dict__,
                    "n_drones": n,
                    "sortie_every": every,
                    "rates": "ForecastRates",
                    "estimates": ("forecast",),
                    "objectives": ("counts",),
                    "duration_s": speed_days * 86400.0,
                    "warmup_s": 0.0,
                }
            ),
        )
        speed_s = time.perf_counter() - t1
        label = "week" if speed_days == 7.0 else "day"
        speed = {"simulated_days": speed_days, "wall_s": speed_s, "city": head}
        targets.append(
            target(
                f"one simulated {label}, {max(drones):g} drones, ForecastRates "
                f"(counts), {head} city",
                speed_s,
                600.0 if label == "week" else 600.0 / 7,
                "s",
            )
        )

    pngs = []
    for tag, result in results.items():
        name = args.name if tag == head else f"{args.name}_{tag}"
        pngs.append(plot(result, results_path(name, ".png")))
    out = write_results(
        args.name,
        quick=args.quick,
        targets=targets,
        headline=head,
        partial=not complete,
        ratio_curves=MONOTONE_NOTE,
        baselines=list(BASELINES),
        summary_ratio="median of the measured per-fleet ratios; lower/upper bounds apart",
        fleets=[f"{k:g}" for k in drones],
        time_sharing="a fleet of 1/m is one drone that flies one sortie in m",
        deal=args.deal,
        rate_power=args.rate_power,
        settings=args.settings,
        tuning_note=(
            "the settings were chosen before the split on all car parks over March-April "
            "2021 (city seed 0, routing seeds 0-3); only a re-tuning on the tune split "
            "(tune half, March) makes the held-out split fully clean"
        ),
        load_average=os.getloadavg(),
        days=days,
        warmup_days=warmup_days,
        wall_s=wall_s,
        workers=args.workers,
        speed=speed,
        splits=splits,
    )
    for t in targets:
        console.print(f"{'met ' if t['met'] else 'MISS'} {t['name']}: {t['value']:.2f} {t['unit']}")
    state = "complete" if complete else "PARTIAL (rerun the same command to carry it on)"
    console.print(f"wrote {out} and {', '.join(map(str, pngs))} in {wall_s:.0f} s; {state}")


if __name__ == "__main__":
    main()
