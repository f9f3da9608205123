"""Claim: re-tuned on the tune split alone, the counts' rate power is still 0.75.

The settings of the scheduling experiment were chosen before the held-out split, on all car
parks over March–April 2021 (docs/scheduling.md, "Probes", 1: the rate power per
objective). This bench redoes that sweep, at a reduced size, on the tune split only (the
tune half of the car parks, March 2021, city seed 0): ForecastRates on the counts with
each rate power of ``--powers``, at the fleets of ``--drones``, every other setting as
``cities.forecast_settings`` has it. The power with the least mean error over the fleets
is the re-tuned choice.

Target: the re-tuned power equals the one in use (``cities.COUNTS_RATE_POWER``).

Usage: ``python bench/schedule_retune.py [--quick]``. ``--quick``: 1/2 and 1 drone for 3
days (1 unscored); the full run: ``--drones`` (1/2, 1, 2) for ``--weeks`` (1, 2 days
unscored). Runs are checkpointed in ``bench/results/schedule_ckpt/NAME/`` as the main
scheduling bench's are, so a rerun carries on.

Writes bench/results/schedule_retune.json and .png (``--name``: NAME.*).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rich.console import Console
from rich.table import Table

from _common import RESULTS_DIR, results_path, target, write_results
from schedule import DATA, parse_fleets
from skyquery.cli.progress import progress_bar
from skyquery.errors import ParamError
from skyquery.experiments.scheduling import ExperimentParams, ScheduleParams, run_experiment
from skyquery.experiments.scheduling.cities import (
    COUNTS_RATE_POWER,
    forecast_params,
    forecast_settings,
    load_city,
)
from skyquery.experiments.scheduling.split import SPLITS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1/2 and 1 drone for 3 days")
    ap.add_argument("--powers", default="0.3333333333333333,0.5,0.75,1.0")
    ap.add_argument("--drones", default="1/2,1,2", help="fleet sizes of the full run")
    ap.add_argument("--weeks", type=float, default=1.0)
    ap.add_argument("--warmup-days", type=float, default=2.0)
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--workers", type=int, default=len(os.sched_getaffinity(0)))
    ap.add_argument("--name", default="schedule_retune")
    args = ap.parse_args()
    try:
        powers = tuple(float(x) for x in args.powers.split(","))
        if args.quick:
            drones, days, warmup_days = (0.5, 1), 3.0, 1.0
        else:
            drones = parse_fleets(args.drones)
            days, warmup_days = 7.0 * args.weeks, args.warmup_days
    except (ParamError, ValueError) as e:
        sys.exit(f"error: {e}")
    if not args.data.is_dir():
        sys.exit(f"error: expected the parking data at {args.data}, found nothing")
    split = SPLITS["tune"]
    truth = load_city("parking", data_dir=args.data, seed=split.city_seed, deal="clustered",
                      split=split)  # fmt: skip
    tuned = dict(forecast_settings(truth))
    t0 = time.perf_counter()
    mae: dict[str, list[float]] = {}
    for power in powers:
        per_objective = tuple(
            (o, replace(f, rate_power=power) if o == "counts" else f) for o, f in tuned.items()
        )
        sim = ScheduleParams(
            duration_s=days * 86400.0,
            warmup_s=warmup_days * 86400.0,
            seed=split.route_seed,
            model_params=forecast_params(truth),
            per_objective=per_objective,
        )
        params = ExperimentParams(
            drones=drones, policies=("ForecastRates",), objectives=("counts",), sim=sim,
            workers=args.workers,
        )  # fmt: skip
        with progress_bar() as bar:
            task = bar.add_task(f"rate power {power:.3g} (days)", total=None)

            def tick(done_s: float, total_s: float, task: Any = task) -> None:
                bar.update(
                    task, completed=round(done_s / 86400, 1), total=round(total_s / 86400, 1)
                )

            res = run_experiment(
                truth, params, tick, checkpoint=RESULTS_DIR / "schedule_ckpt" / args.name
            )
        mae[f"{power:.4g}"] = res.errors["ForecastRates"]["counts"]
    wall_s = time.perf_counter() - t0

    mean = {p: sum(v) / len(v) for p, v in mae.items()}
    best = min(mean, key=lambda p: mean[p])
    table = Table(title=f"counts MAE on the tune split ({truth.label})")
    table.add_column("rate power")
    for k in drones:
        table.add_column(f"{k:g} drones", justify="right")
    table.add_column("mean", justify="right")
    for p, row in mae.items():
        table.add_row(p, *(f"{v:.3f}" for v in row), f"{mean[p]:.3f}")
    Console().print(table)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.8, 3.6))
    for j, k in enumerate(drones):
        ax.plot([float(p) for p in mae], [mae[p][j] for p in mae], "o-", label=f"{k:g} drones")
    ax.set_xlabel("counts' rate power")
    ax.set_ylabel("parked cars per cell (MAE)")
    ax.set_title("Re-tuning on the tune split (March, tune half)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    png = results_path(args.name, ".png")
    fig.savefig(png, dpi=120)
    plt.close(fig)
    targets = [target("re-tuned counts rate power", float(best), COUNTS_RATE_POWER, "", "==")]
    out = write_results(
        args.name, quick=args.quick, targets=targets, split=split.to_dict(), city=truth.label,
        drones=[f"{k:g}" for k in drones], days=days, warmup_days=warmup_days, powers=powers,
        mae=mae, mean_mae=mean, chosen=float(best), in_use=COUNTS_RATE_POWER, wall_s=wall_s,
        load_average=os.getloadavg(),
    )  # fmt: skip
    Console().print(f"re-tuned power {best} (in use {COUNTS_RATE_POWER}); wrote {out}, {png}")


if __name__ == "__main__":
    main()
