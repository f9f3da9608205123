"""Claim: at the scheduler's sizes (100-400 cells) a 2 s plan is within 1 % of the best known.

The instances are the routing problems that the scheduler poses at take-off, captured
from the city-scale scheduling run on the real city layout (``bench/_route_capture.py``;
``bench/data/route/``, checked against the checksums of its manifest): one drone at the
depot with a one-hour battery at 40 mph, the 512 m cells with their 43 s sweep, the
scheduler's priorities as prizes. Per city seed four cases (take-off, cells): (20, 400),
(36, 300), (36, 200), (44, 100), each cut to its largest priorities as the scheduler's
``max_candidates`` does. City seed 0 is the **tune** split, seeds 1 and 2 the **report**
split; every number that the targets read is from the report split.

Each case is re-planned once: round 1 is the captured problem, round 2 the same cells with
the priorities moved (``routing.rounds.moved``: prizes re-drawn within about 15 %, 10 %
of the cells claimed by another drone). The *previous plan* is the router's own plan of
round 1 with the benchmark's budget; round 2 is then solved **cold** (from scratch) and
**warm** (``solve(..., initial=plan_cell_ids(round1, previous))``), side by side.

- The budget is an iteration count (reproducible on any load), tuned on the tune split:
  the largest of ``ITER_GRID`` whose slowest run takes at most ``CPU_BUDGET_S`` of CPU,
  with PyVRP's late-acceptance history (its default 300, or ``SHORT_HISTORY``) chosen
  by the tune split's mean gap. The search's CPU time (PyVRP is single-threaded) is what
  the 2 s target reads; the wall time on this shared machine is recorded beside it.
- References: the best score seen for the instance over every run here, including
  ``REF_SEEDS`` long PyVRP runs (``REF_S`` wall each, no iteration cap), OR-Tools for
  ``REF_S`` from the best of them, and the exact solver where it runs. Gap = (reference -
  score) / reference.
- Upper bounds: the fractional-knapsack bound (``routing.bounds``) on every instance, and
  the dual bound of the exact flow MIP (``tests/routing/_exact.py``, HiGHS) for ``EXACT_S``
  on the 100-cell ones; the smaller is reported with the gap to it.
- OR-Tools (the paper's solver) runs cold and warm on the same inputs with the same 2 s,
  of wall clock (it has no iteration budget).

Usage: ``python bench/route_sizes.py [--quick] [--capture]``. ``--capture`` re-runs the
scheduler and rewrites ``bench/data/route`` (the same command gives the same files).
Writes bench/results/route_sizes.json and route_sizes.png.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "routing"))

from rich.console import Console
from rich.progress import Progress
from rich.table import Table

import _route_capture as capture
from _common import machine, results_path, target, write_results
from skyquery.routing import RoutingProblem, plan_cell_ids, solve
from skyquery.routing.backends import SHORT_HISTORY
from skyquery.routing.bounds import knapsack_bound
from skyquery.routing.rounds import moved, top_cells
from skyquery.routing.solve import candidate_cells, warm_routes

#: (take-off, cells) per city seed.
CASES: tuple[tuple[int, int], ...] = ((20, 400), (36, 300), (36, 200), (44, 100))
TUNE_SEEDS: tuple[int, ...] = (0,)
REPORT_SEEDS: tuple[int, ...] = (1, 2)
#: The target: CPU seconds per plan.
CPU_BUDGET_S = 2.0
#: Iteration budgets tried on the tune split.
ITER_GRID: tuple[int, ...] = (1000, 2000, 3000, 4000)
#: Late-acceptance histories tried on the tune split (None: PyVRP's default, 300).
HISTORIES: tuple[int | None, ...] = (None, SHORT_HISTORY)
#: Wall-clock cap of an iteration-budget run: far above what it needs, so that the
#: iteration count is what stops it (a run that meets the cap is counted).
WALL_CAP_S = 30.0
#: Seed of the measured runs; the long reference runs use REF_SEEDS.
RUN_SEED = 1
REF_SEEDS: tuple[int, ...] = (100, 101)
REF_S = 8.0
EXACT_MAX_CELLS = 100
EXACT_S = 30.0
#: Fractions of the tuned iteration budget for the gap-versus-time curve.
CURVE: tuple[float, ...] = (0.125, 0.25, 0.5, 1.0)


@dataclass
class Case:
    """One instance: its split, the two rounds, and every score seen for round 2."""

    name: str
    split: str
    round1: RoutingProblem
    round2: RoutingProblem
    seen: list[float]

    @property
    def n_cells(self) -> int:
        """Candidate cells of round 2 (after the claimed ones)."""
        return len(candidate_cells(self.round2)[0])


def build_cases(quick: bool) -> list[Case]:
    """The tune and report instances (quick: one case per split)."""
    cases = []
    for split, seeds in (("tune", TUNE_SEEDS), ("report", REPORT_SEEDS)):
        for seed in seeds[:1] if quick else seeds:
            for takeoff, n in CASES[-1:] if quick else CASES:
                r1 = top_cells(capture.load(seed, takeoff), n)
                name = f"city{seed}_t{takeoff}_n{n}"
                r2 = moved(r1, zlib.crc32(name.encode()))
                cases.append(Case(name, split, r1, r2, []))
    return cases


def timed(problem: RoutingProblem, solver: str, **kw: Any) -> dict[str, Any]:
    """One solve with its score, CPU seconds of this process, wall seconds and route."""
    cpu0, wall0 = time.process_time(), time.perf_counter()
    plan = solve(problem, solver, **kw)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    return {
        "score": plan.score,
        "cpu_s": cpu,
        "wall_s": wall,
        "cells": len(plan.routes[0].cells) if plan.routes else 0,
        "ids": plan_cell_ids(problem, plan),
    }


def pyvrp_run(
    problem: RoutingProblem, iterations: int, history: int | None, initial: Any = None
) -> dict[str, Any]:
    """PyVRP with an iteration budget (the wall cap only as a safety net)."""
    r = timed(
        problem,
        "pyvrp",
        time_limit_s=WALL_CAP_S,
        seed=RUN_SEED,
        max_iterations=iterations,
        history_length=history,
        initial=initial,
    )
    r["capped"] = r["wall_s"] >= WALL_CAP_S * 0.99
    return r


def reference_runs(case: Case, ref_s: float, exact_s: float) -> dict[str, Any]:
    """Long PyVRP runs, OR-Tools from their best, and the exact solver where it runs."""
    runs = [
        timed(case.round2, "pyvrp", time_limit_s=ref_s, seed=s, history_length=h)
        for s in REF_SEEDS
        for h in HISTORIES
    ]
    best = max(runs, key=lambda r: r["score"])
    orr = timed(case.round2, "ortools", time_limit_s=ref_s, initial=best["ids"])
    out: dict[str, Any] = {
        "pyvrp_scores": [r["score"] for r in runs],
        "ortools_from_best": orr["score"],
        "knapsack_bound": knapsack_bound(case.round2),
    }
    case.seen += [*out["pyvrp_scores"], orr["score"]]
    out["bound"] = out["knapsack_bound"]
    if case.n_cells <= EXACT_MAX_CELLS and exact_s > 0:
        from _exact import solve_exact

        ex = solve_exact(case.round2, time_limit_s=exact_s)
        out |= {"exact_score": ex.plan.score, "exact_bound": ex.bound, "exact_optimal": ex.optimal}
        case.seen.append(ex.plan.score)
        out["bound"] = min(out["bound"], ex.bound)
    return out


def start_score(problem: RoutingProblem, ids: list[list[int]]) -> float:
    """The prize of a warm start on ``problem`` after the cut to its candidates and battery."""
    cand, reason = candidate_cells(problem)
    if reason is not None:
        return 0.0
    routes = warm_routes(problem, cand, ids)
    return float(sum(problem.cells.prize[cand[r]].sum() for r in routes if r))


def gap(case: Case, score: float) -> float:
    """(reference - score) / reference, the reference being the best score seen."""
    ref = max(case.seen)
    return 0.0 if ref <= 0 else (ref - score) / ref


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one case per split, short references")
    ap.add_argument("--capture", action="store_true", help="re-run the scheduler, rewrite data")
    args = ap.parse_args()
    console = Console()
    if args.capture:
        console.print("capturing the scheduler's problems (three scheduling runs) ...")
        capture.capture()
    manifest = capture.check_manifest()
    cases = build_cases(args.quick)
    ref_s, exact_s = (2.0, 0.0) if args.quick else (REF_S, EXACT_S)
    iter_grid = ITER_GRID[:2] if args.quick else ITER_GRID
    load_start = os.getloadavg()
    rows: dict[str, dict[str, Any]] = {c.name: {"split": c.split} for c in cases}

    with Progress(console=console) as bar:
        task = bar.add_task("references", total=len(cases))
        for c in cases:
            rows[c.name]["n_cells"] = c.n_cells
            rows[c.name]["reference_runs"] = reference_runs(c, ref_s, exact_s)
            bar.advance(task)

        # Tuning: iteration budget and history on the tune split, cold and warm.
        tune = [c for c in cases if c.split == "tune"]
        grid: list[dict[str, Any]] = []
        task = bar.add_task("tuning", total=len(iter_grid) * len(HISTORIES) * len(tune))
        for it in iter_grid:
            for h in HISTORIES:
                runs = []
                for c in tune:
                    prev = pyvrp_run(c.round1, it, h)
                    cold = pyvrp_run(c.round2, it, h)
                    warm = pyvrp_run(c.round2, it, h, initial=prev["ids"])
                    c.seen += [cold["score"], warm["score"]]
                    runs.append((c, cold, warm))
                    bar.advance(task)
                grid.append({"iterations": it, "history": h, "runs": runs})
        for g in grid:
            runs = g.pop("runs")
            g["max_cpu_s"] = max(max(r[1]["cpu_s"], r[2]["cpu_s"]) for r in runs)
            g["mean_gap_cold_pct"] = 100 * statistics.fmean(gap(c, r["score"]) for c, r, _ in runs)
            g["mean_gap_warm_pct"] = 100 * statistics.fmean(gap(c, w["score"]) for c, _, w in runs)
        fits = [g for g in grid if g["max_cpu_s"] <= CPU_BUDGET_S] or [grid[0]]
        iterations = max(g["iterations"] for g in fits)
        at_it = [g for g in fits if g["iterations"] == iterations]
        history = min(at_it, key=lambda g: g["mean_gap_warm_pct"] + g["mean_gap_cold_pct"])[
            "history"
        ]
        console.print(f"tuned: {iterations} iterations, history {history or 'default (300)'}")

        # Report split: the tuned PyVRP (a curve of budgets), PyVRP's defaults, OR-Tools.
        report = [c for c in cases if c.split == "report"]
        curve_its = sorted({max(1, round(iterations * f)) for f in CURVE})
        task = bar.add_task("report", total=len(report))
        for c in report:
            r = rows[c.name]
            prev = pyvrp_run(c.round1, iterations, history)
            r["previous_plan_round1_score"] = prev["score"]
            r["previous_plan_score"] = start_score(c.round2, prev["ids"])
            r["curve"] = {
                mode: [
                    pyvrp_run(c.round2, it, history, prev["ids"] if mode == "warm" else None)
                    for it in curve_its
                ]
                for mode in ("cold", "warm")
            }
            default_prev = pyvrp_run(c.round1, iterations, None)
            r["pyvrp_default_history"] = {
                "cold": pyvrp_run(c.round2, iterations, None),
                "warm": pyvrp_run(c.round2, iterations, None, default_prev["ids"]),
            }
            r["ortools"] = {
                "cold": timed(c.round2, "ortools", time_limit_s=CPU_BUDGET_S),
                "warm": timed(c.round2, "ortools", time_limit_s=CPU_BUDGET_S, initial=prev["ids"]),
            }
            r["rerun_warm"] = pyvrp_run(c.round2, iterations, history, prev["ids"])
            runs = [*r["curve"]["cold"], *r["curve"]["warm"]]
            runs += [*r["pyvrp_default_history"].values(), *r["ortools"].values()]
            c.seen += [x["score"] for x in runs]
            bar.advance(task)

    # Gaps against the final references (the best seen over the whole run).
    for c in cases:
        r = rows[c.name]
        r["reference"] = max(c.seen)
        r["bound"] = r["reference_runs"]["bound"]
        r["reference_gap_to_bound_pct"] = 100 * (r["bound"] - r["reference"]) / r["bound"]
    summary = summarize(report, rows, curve_its, iterations)
    targets = [
        target("report split: mean gap, warm start, tuned budget", summary["warm"], 1.0, "%"),
        target("report split: mean gap, cold start, tuned budget", summary["cold"], 1.0, "%"),
        target("report split: worst CPU time per plan", summary["max_cpu_s"], CPU_BUDGET_S, "s"),
        target(
            "report split: plans that differ on a rerun (iteration budget)",
            summary["rerun_differs"],
            0,
            "plans",
        ),
        target(
            "report split: runs stopped by the wall-clock cap, not the iteration budget",
            summary["capped"],
            0,
            "runs",
        ),
    ]
    print_tables(console, cases, rows, grid, summary)
    for r in rows.values():  # the route ids are bulky and say nothing in the JSON
        for x in _all_runs(r):
            x.pop("ids", None)
    plot(summary, rows, report)
    load = {"start": load_start, "end": os.getloadavg()}
    out = write_results(
        "route_sizes",
        quick=args.quick,
        targets=targets,
        data=manifest,
        tuned={"iterations": iterations, "history": history, "grid": grid},
        split={"tune_city_seeds": list(TUNE_SEEDS), "report_city_seeds": list(REPORT_SEEDS)},
        settings={
            "cases": [list(x) for x in CASES],
            "cpu_budget_s": CPU_BUDGET_S,
            "wall_cap_s": WALL_CAP_S,
            "run_seed": RUN_SEED,
            "ref_seeds": list(REF_SEEDS),
            "ref_s": ref_s,
            "exact_s": exact_s,
            "exact_max_cells": EXACT_MAX_CELLS,
            "curve_iterations": curve_its,
        },
        summary=summary,
        instances=rows,
        load_average=load,
        machine_info=machine(),
    )
    met = sum(t["met"] for t in targets)
    console.print(f"{met}/{len(targets)} targets met; wrote {out}")


def _all_runs(r: dict[str, Any]) -> list[dict[str, Any]]:
    runs = [*r.get("curve", {}).get("cold", []), *r.get("curve", {}).get("warm", [])]
    runs += [*r.get("pyvrp_default_history", {}).values(), *r.get("ortools", {}).values()]
    return runs + ([r["rerun_warm"]] if "rerun_warm" in r else [])


def summarize(
    report: list[Case], rows: dict[str, dict[str, Any]], curve_its: list[int], iterations: int
) -> dict[str, Any]:
    """Mean gaps on the report split, per start and solver, and the curve's means."""
    by = {c.name: c for c in report}

    def mean_gap(pick: Any) -> float:
        return 100 * statistics.fmean(gap(by[n], pick(rows[n])["score"]) for n in by)

    last = len(curve_its) - 1
    curve = {
        mode: [
            {
                "iterations": it,
                "mean_cpu_s": statistics.fmean(rows[n]["curve"][mode][i]["cpu_s"] for n in by),
                "mean_gap_pct": mean_gap(lambda r, i=i, m=mode: r["curve"][m][i]),
            }
            for i, it in enumerate(curve_its)
        ]
        for mode in ("cold", "warm")
    }
    tuned = [x for n in by for m in ("cold", "warm") for x in rows[n]["curve"][m]]
    return {
        "iterations": iterations,
        "cold": mean_gap(lambda r: r["curve"]["cold"][last]),
        "warm": mean_gap(lambda r: r["curve"]["warm"][last]),
        "worst_cold": 100 * max(gap(by[n], rows[n]["curve"]["cold"][last]["score"]) for n in by),
        "worst_warm": 100 * max(gap(by[n], rows[n]["curve"]["warm"][last]["score"]) for n in by),
        "default_history_cold": mean_gap(lambda r: r["pyvrp_default_history"]["cold"]),
        "default_history_warm": mean_gap(lambda r: r["pyvrp_default_history"]["warm"]),
        "ortools_cold": mean_gap(lambda r: r["ortools"]["cold"]),
        "ortools_warm": mean_gap(lambda r: r["ortools"]["warm"]),
        "previous_plan": mean_gap(lambda r: {"score": r["previous_plan_score"]}),
        "mean_gap_to_bound_of_reference_pct": statistics.fmean(
            rows[n]["reference_gap_to_bound_pct"] for n in by
        ),
        "max_cpu_s": max(x["cpu_s"] for x in tuned),
        "capped": sum(x["capped"] for x in tuned),
        "rerun_differs": sum(
            rows[n]["rerun_warm"]["ids"] != rows[n]["curve"]["warm"][last]["ids"] for n in by
        ),
        "curve": curve,
    }


def print_tables(
    console: Console,
    cases: list[Case],
    rows: dict[str, dict[str, Any]],
    grid: list[dict[str, Any]],
    summary: dict[str, Any],
) -> None:
    """The tuning grid, the per-instance table and the summary."""
    t = Table(title="tune split: iteration budget x history (PyVRP)")
    for col in ("iterations", "history", "max CPU s", "mean gap cold %", "mean gap warm %"):
        t.add_column(col, justify="right")
    for g in grid:
        t.add_row(
            str(g["iterations"]),
            str(g["history"] or 300),
            f"{g['max_cpu_s']:.2f}",
            f"{g['mean_gap_cold_pct']:.2f}",
            f"{g['mean_gap_warm_pct']:.2f}",
        )
    console.print(t)
    t = Table(title="gap % to the best seen; bound = min(knapsack, exact MIP); ort = OR-Tools")
    for col in ("instance", "split", "cells", "best", "bound", "best-bound %"):
        t.add_column(col, justify="right")
    for col in ("cold", "warm", "ort cold", "ort warm"):
        t.add_column(col, justify="right")
    for c in cases:
        r = rows[c.name]
        cells = [c.name, c.split, str(r["n_cells"]), f"{r['reference']:.0f}", f"{r['bound']:.0f}"]
        cells.append(f"{r['reference_gap_to_bound_pct']:.1f}")
        if "curve" in r:
            cells += [
                f"{100 * gap(c, r['curve']['cold'][-1]['score']):.2f}",
                f"{100 * gap(c, r['curve']['warm'][-1]['score']):.2f}",
                f"{100 * gap(c, r['ortools']['cold']['score']):.2f}",
                f"{100 * gap(c, r['ortools']['warm']['score']):.2f}",
            ]
        else:
            cells += ["-"] * 4
        t.add_row(*cells)
    console.print(t)
    s = Table(title=f"report split, mean gap % ({summary['iterations']} PyVRP iterations, 2 s)")
    for col in ("start", "PyVRP tuned", "PyVRP default history", "OR-Tools 2 s wall"):
        s.add_column(col, justify="right")
    for mode in ("cold", "warm"):
        s.add_row(
            mode,
            f"{summary[mode]:.2f}",
            f"{summary['default_history_' + mode]:.2f}",
            f"{summary['ortools_' + mode]:.2f}",
        )
    console.print(s)
    console.print(
        f"the warm start itself (round 1's plan, cut to round 2): {summary['previous_plan']:.2f} % "
        "below the best known; "
        f"references {summary['mean_gap_to_bound_of_reference_pct']:.1f} % below the bounds"
    )


def plot(summary: dict[str, Any], rows: dict[str, dict[str, Any]], report: list[Case]) -> None:
    """Mean gap against mean CPU time, cold and warm; per-instance gaps at the budget."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5))
    for mode, style in (("cold", "o-"), ("warm", "s-")):
        pts = summary["curve"][mode]
        a.plot([p["mean_cpu_s"] for p in pts], [p["mean_gap_pct"] for p in pts], style, label=mode)
    a.axhline(1.0, color="r", lw=0.6, ls="--", label="target 1 %")
    a.axvline(CPU_BUDGET_S, color="k", lw=0.6, ls=":")
    a.set_xlabel("mean CPU s per plan (PyVRP, iteration budgets)")
    a.set_ylabel("mean gap to the best known %")
    a.set_title("report split: gap vs time, cold vs warm")
    a.legend()
    names = [c.name for c in report]
    x = range(len(names))
    for k, (mode, off) in enumerate((("cold", -0.2), ("warm", 0.2))):
        g = [100 * gap(c, rows[c.name]["curve"][mode][-1]["score"]) for c in report]
        b.bar([i + off for i in x], g, width=0.4, label=f"PyVRP {mode}", color=f"C{k}")
    b.set_xticks(list(x), names, rotation=45, ha="right", fontsize=7)
    b.axhline(1.0, color="r", lw=0.6, ls="--")
    b.set_ylabel("gap %")
    b.set_title("per instance at the tuned budget")
    b.legend()
    fig.tight_layout()
    fig.savefig(results_path("route_sizes", ".png"), dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
