"""Claim: the router reaches the orienteering optima and re-routes a city in under a second.

Runs each solver (OR-Tools as in the paper, PyVRP, and "best" = PyVRP for 80 % of the
budget, then OR-Tools from PyVRP's routes) side by side on the same inputs:

- the 49 Tsiligirides instances against their proven optima (target: every one at it);
- the Chao–Golden–Wasil TOP sets p1, p2 and p3 against the best-known scores (targets:
  mean gap <= 0.5 %, no instance worse than 3 %, <= 2 s per instance). Three instances
  are scored against their proven optimum with exact Euclidean distances, which is below
  the literature's best-known score (proofs: ``bench/route_exact.py``, the exact flow
  MIP of ``tests/routing/_exact.py``): p1.3.h 70 (listed 75), p1.3.o 205 (listed 215)
  and p2.3.h 165 (listed 170). Both numbers are in the table and the JSON;
- re-routing latency on a synthetic city (600 cells on a 200 m grid, Manhattan metric,
  6 drones, half of them in the air, seeded random prizes): target <= 1 s.

It also lists, per instance, OR-Tools' score in the previous session's run
(``bench/results/route_before.json``: the plain set-up before the multi-start and the
ruin-and-recreate operators) beside its score now, and records the load average.

Usage: ``python bench/route.py [--quick]``. Writes bench/results/route.json and route.png.
Timing on a shared 2-core machine is noisy; the time limit leaves headroom for it.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rich.console import Console
from rich.table import Table

from _common import machine, results_path, target, write_results
from skyquery.routing import (
    SOLVERS,
    Cells,
    Drone,
    RoutingProblem,
    read_instance,
    solve,
)

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "routing"
#: The previous session's full run (plain OR-Tools set-up, "best" = half/half), kept so
#: that each run lists, per instance, what OR-Tools scored before and scores now.
BEFORE = Path(__file__).resolve().parent / "results" / "route_before.json"
#: Proven optima with exact Euclidean distances where the literature's best-known score
#: is unreachable (bench/route_exact.py proves each; p2.3.h is also in the data README).
REFERENCE_FIXES = {"p1.3.h.txt": 70.0, "p1.3.o.txt": 205.0, "p2.3.h.txt": 165.0}


def city_problem(seed: int = 7) -> RoutingProblem:
    """600 cells of a 25 x 25 grid (200 m), 6 drones (3 in the air), seeded prizes."""
    rng = np.random.default_rng(seed)
    side, cell_m = 25, 200.0
    ii, jj = np.meshgrid(np.arange(side), np.arange(side))
    xy = np.column_stack([ii.ravel(), jj.ravel()]) * cell_m - side * cell_m / 2
    idx = rng.choice(len(xy), 600, replace=False)
    cells = Cells.from_columns(
        x_m=xy[idx, 0], y_m=xy[idx, 1], prize=rng.gamma(2.0, 1.0, 600), dwell_s=10.0
    )
    drones = []
    for i in range(6):
        x, y = rng.uniform(-1500, 1500, 2) if i < 3 else (0.0, 0.0)
        drones.append(Drone(f"d{i}", float(x), float(y), battery_s=900.0, speed_mps=15.0))
    return RoutingProblem((0.0, 0.0), tuple(drones), cells, metric="manhattan")


def run_set(
    files: list[Path],
    refs: dict[str, float],
    solver: str,
    limit_s: float,
    literature: dict[str, float] | None = None,
) -> list[dict]:
    """Solve each instance; its gap to the reference, and to the literature's best-known
    score where ``literature`` lists one (the same number except for the proven optima)."""
    rows = []
    for f in files:
        inst = read_instance(f)
        problem = inst.to_problem()
        t0 = time.perf_counter()
        plan = solve(problem, solver, limit_s)
        wall = time.perf_counter() - t0
        over = [
            r.duration_s - inst.tmax for r in plan.routes if r.duration_s > inst.tmax * (1 + 1e-9)
        ]
        if over:
            raise SystemExit(f"{f.name}: {solver} returned a route over tmax by {max(over)}")
        ref = refs[f.name]
        gap = 0.0 if ref == 0 else (ref - plan.score) / ref
        rows.append(
            {
                "instance": f.name,
                "ref": ref,
                "score": plan.score,
                "gap": gap,
                **_literature_gap(f.name, plan.score, literature),
                "time_s": wall,
                "repaired": plan.repaired,
            }
        )
    return rows


def _literature_gap(name: str, score: float, literature: dict[str, float] | None) -> dict:
    if literature is None or name not in literature:
        return {}
    lit = literature[name]
    return {"literature": lit, "gap_literature": 0.0 if lit == 0 else (lit - score) / lit}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a reduced run (under two minutes)")
    ap.add_argument("--time-limit", type=float, default=1.6, help="solver budget per instance")
    ap.add_argument("--latency-limit", type=float, default=0.6, help="solver budget, city")
    ap.add_argument("--data", type=Path, default=DATA, help="the shared routing data folder")
    args = ap.parse_args()
    console = Console()

    tsi_refs = {
        r["instance"]: float(r["optimal_score"])
        for r in csv.DictReader((args.data / "tsiligirides" / "optimal_values.csv").open())
    }
    tsi_files = sorted((args.data / "tsiligirides").glob("set-*/*.txt"))
    top_refs = {}
    top_literature = {}
    caveats = []
    for line in (args.data / "chao_top" / "best_known.txt").read_text().splitlines():
        if line.strip():
            name, val = line.split()
            top_refs[name] = REFERENCE_FIXES.get(name, float(val))
            top_literature[name] = float(val)
            if name in REFERENCE_FIXES:
                caveats.append(
                    {
                        "instance": name,
                        "literature": float(val),
                        "proven_optimum": REFERENCE_FIXES[name],
                    }
                )
    notes = Table(title="references replaced by proven optima (exact Euclidean distances)")
    for col in ("instance", "literature best-known", "proven optimum (reference)"):
        notes.add_column(col)
    for c in caveats:
        notes.add_row(c["instance"], f"{c['literature']:g}", f"{c['proven_optimum']:g}")
    console.print(notes)
    top_files = sorted(
        f
        for d in ("Set_32_234", "Set_21_234", "Set_33_234")
        for f in (args.data / "chao_top" / d).glob("*.txt")
    )
    solvers = SOLVERS
    limit = args.time_limit
    if args.quick:
        tsi_files, top_files = tsi_files[::7], top_files[::16]
        solvers = ("ortools", "pyvrp")
        limit = min(limit, 1.0)

    load_start = os.getloadavg()
    results: dict[str, dict] = {}
    for s in solvers:
        console.print(f"[bold]{s}[/]: {len(tsi_files)} Tsiligirides, {len(top_files)} TOP")
        tsi = run_set(tsi_files, tsi_refs, s, limit)
        top = run_set(top_files, top_refs, s, limit, top_literature)
        city = city_problem()
        t0 = time.perf_counter()
        plan = solve(city, s, args.latency_limit)
        latency = time.perf_counter() - t0
        results[s] = {
            "tsiligirides": tsi,
            "top": top,
            "latency_s": latency,
            "city_score": plan.score,
        }

    targets = []
    summary = Table(title="routing benchmark (gap = (reference - score) / reference)")
    for col in (
        "solver",
        "Tsi at opt",
        "Tsi max time s",
        "TOP mean gap %",
        "TOP max gap %",
        "TOP mean / max gap vs literature %",
        "TOP max time s",
        "city latency s",
        "city score",
    ):
        summary.add_column(col, justify="right")
    for s, r in results.items():
        tsi, top = r["tsiligirides"], r["top"]
        at_opt = sum(x["score"] >= x["ref"] for x in tsi)
        all_t = [x["time_s"] for x in tsi + top]
        mean_gap = 100 * statistics.fmean(x["gap"] for x in top)
        max_gap = 100 * max(x["gap"] for x in top)
        lit_gaps = [x["gap_literature"] for x in top]
        r["top_gap_literature_pct"] = {
            "mean": 100 * statistics.fmean(lit_gaps),
            "max": 100 * max(lit_gaps),
        }
        summary.add_row(
            s,
            f"{at_opt}/{len(tsi)}",
            f"{max(x['time_s'] for x in tsi):.2f}",
            f"{mean_gap:.3f}",
            f"{max_gap:.2f}",
            f"{r['top_gap_literature_pct']['mean']:.3f} / {r['top_gap_literature_pct']['max']:.2f}",
            f"{max(x['time_s'] for x in top):.2f}",
            f"{r['latency_s']:.3f}",
            f"{r['city_score']:.2f}",
        )
        targets += [
            target(
                f"{s}: Tsiligirides instances below their optimum",
                len(tsi) - at_opt,
                0,
                "instances",
            ),
            target(f"{s}: TOP p1-p3 mean gap", mean_gap, 0.5, "%"),
            target(f"{s}: TOP p1-p3 worst gap", max_gap, 3.0, "%"),
            target(f"{s}: worst time per instance", max(all_t), 2.0, "s"),
            target(f"{s}: re-routing latency, 600 cells, 6 drones", r["latency_s"], 1.0, "s"),
        ]
    console.print(summary)

    # Which solver wins where (instances where the scores differ).
    if len(results) > 1:
        wins = Table(title="instances where the solvers differ (score per solver)")
        wins.add_column("instance")
        for s in results:
            wins.add_column(s, justify="right")
        names = [x["instance"] for x in next(iter(results.values()))["tsiligirides"]] + [
            x["instance"] for x in next(iter(results.values()))["top"]
        ]
        by = {
            s: {x["instance"]: x["score"] for x in r["tsiligirides"] + r["top"]}
            for s, r in results.items()
        }
        for n in names:
            scores = [by[s][n] for s in results]
            if len(set(scores)) > 1:
                wins.add_row(n, *(f"{v:g}" for v in scores))
        console.print(wins)

    gaps = Table(title="instances below the reference")
    for col in ("solver", "instance", "score", "reference", "gap %", "time s"):
        gaps.add_column(col)
    for s, r in results.items():
        for x in r["tsiligirides"] + r["top"]:
            if x["gap"] > 0:
                gaps.add_row(
                    s,
                    x["instance"],
                    f"{x['score']:g}",
                    f"{x['ref']:g}",
                    f"{100 * x['gap']:.2f}",
                    f"{x['time_s']:.2f}",
                )
    console.print(gaps)

    before_after = compare_before(results)
    if before_after:
        ba = Table(title=f"OR-Tools per instance: before ({BEFORE.name}) and now")
        for col in ("instance", "reference", "before", "now"):
            ba.add_column(col, justify="right")
        for row in before_after:
            ba.add_row(row["instance"], f"{row['ref']:g}", f"{row['before']:g}", f"{row['now']:g}")
        console.print(ba)
    repaired = {
        s: sum(x["repaired"] for x in r["tsiligirides"] + r["top"]) for s, r in results.items()
    }
    load = {"start": load_start, "end": os.getloadavg()}
    console.print(f"cells dropped by the float repair: {repaired}; load average {load}")

    plot(results)
    out = write_results(
        "route",
        quick=args.quick,
        targets=targets,
        time_limit_s=limit,
        latency_limit_s=args.latency_limit,
        reference_caveats=caveats,
        ortools_before_after=before_after,
        repaired_cells=repaired,
        load_average=load,
        results=results,
        machine_info=machine(),
    )
    met = sum(t["met"] for t in targets)
    console.print(f"{met}/{len(targets)} targets met; wrote {out}")


def compare_before(results: dict[str, dict]) -> list[dict]:
    """OR-Tools' score per instance in BEFORE and now, where either is below the reference."""
    if "ortools" not in results or not BEFORE.exists():
        return []
    old = json.loads(BEFORE.read_text())["results"].get("ortools", {})
    was = {x["instance"]: x["score"] for x in old.get("tsiligirides", []) + old.get("top", [])}
    now = results["ortools"]["tsiligirides"] + results["ortools"]["top"]
    return [
        {
            "instance": x["instance"],
            "ref": x["ref"],
            "before": was[x["instance"]],
            "now": x["score"],
        }
        for x in now
        if x["instance"] in was and min(was[x["instance"]], x["score"]) < x["ref"]
    ]


def plot(results: dict[str, dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(12, 7))
    for ax, key, title in zip(
        axes, ("tsiligirides", "top"), ("Tsiligirides", "Chao TOP p1-p3"), strict=True
    ):
        for i, (s, r) in enumerate(results.items()):
            g = [100 * x["gap"] for x in r[key]]
            ax.plot(np.arange(len(g)) + 0.15 * i, g, "o", ms=3, label=s)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_title(f"{title}: gap to the reference per instance")
        ax.set_ylabel("gap %")
        ax.legend()
    axes[1].axhline(3.0, color="r", lw=0.5, ls="--")
    axes[1].set_xlabel("instance (file order)")
    fig.tight_layout()
    fig.savefig(results_path("route", ".png"), dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
