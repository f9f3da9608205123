"""Claim: the proven optima of the TOP instances that no heuristic reaches.

p1.3.h and p1.3.o are listed with best-known scores 75 and 215, and p2.3.h with 170,
but no solver (OR-Tools, PyVRP, any seed or time limit) finds more than 70, 205 and
165. This script settles them with the exact solver (``tests/routing/_exact.py``: a
single-commodity flow MIP solved by HiGHS, every route re-checked in float64 with exact
Euclidean distances) and writes the proven optima that ``bench/route.py`` then uses as
its references, with the literature values beside them.

Usage: ``python bench/route_exact.py [--quick] [INSTANCE ...]``. ``--quick`` proves
only p1.3.h and p2.3.h (seconds); the full run adds p1.3.o (85 s alone on the 2-core
machine, 5 min when it is shared).
Writes bench/results/route_exact.json and, from it, ``docs/routing_proofs.md``: the model,
the solver, each optimal tour with its length in floating point, so that anyone can
re-check the optima by hand. ``--doc-only`` rewrites that page from the committed JSON
without solving again.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "routing"))
from _exact import solve_exact
from rich.console import Console
from rich.table import Table

from _common import machine, results_path, target, write_results
from skyquery.routing import read_instance

ROOT = Path(__file__).resolve().parents[1]
PROOFS_DOC = ROOT / "docs" / "routing_proofs.md"
DATA = ROOT.parent / "shared" / "data" / "routing" / "chao_top"
SETS = {"p1": "Set_32_234", "p2": "Set_21_234", "p3": "Set_33_234"}
DEFAULT = ("p1.3.h.txt", "p2.3.h.txt", "p1.3.o.txt")
QUICK = ("p1.3.h.txt", "p2.3.h.txt")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("instances", nargs="*", help="TOP file names, e.g. p1.3.o.txt")
    ap.add_argument("--quick", action="store_true", help="only the two fast proofs")
    ap.add_argument("--time-limit", type=float, default=600.0, help="per instance, seconds")
    ap.add_argument("--data", type=Path, default=DATA, help="the chao_top folder")
    ap.add_argument(
        "--doc-only", action="store_true", help="rewrite docs/routing_proofs.md from the JSON"
    )
    args = ap.parse_args()
    if args.doc_only:
        doc = json.loads(results_path("route_exact", ".json").read_text())
        # Files from before write_results recorded its command keep it in machine_info.
        how = doc.get("how") or "python bench/route_exact.py"
        when = doc.get("when_utc") or doc.get("machine_info", {}).get("when_utc", "?")
        write_proofs(doc["instances"], args.data, how, when)
        print(f"wrote {PROOFS_DOC}")
        return
    console = Console()
    names = tuple(args.instances) or (QUICK if args.quick else DEFAULT)
    literature = {}
    for line in (args.data / "best_known.txt").read_text().splitlines():
        if line.strip():
            name, val = line.split()
            literature[name] = float(val)

    rows = []
    table = Table(title="TOP instances: literature best-known vs proven optimum (exact distances)")
    for col in ("instance", "literature", "proven optimum", "status", "time s", "routes"):
        table.add_column(col)
    for name in names:
        path = args.data / SETS[name.split(".")[0]] / name
        inst = read_instance(path)
        problem = inst.to_problem()
        t0 = time.perf_counter()
        res = solve_exact(problem, time_limit_s=args.time_limit)
        wall = time.perf_counter() - t0
        paths = inst.paths(res.plan, problem)
        over = max(r.duration_s for r in res.plan.routes) - inst.tmax
        rows.append(
            {
                "instance": name,
                "literature": literature[name],
                "score": res.plan.score,
                "bound": res.bound,
                "optimal": res.optimal,
                "time_s": wall,
                "tmax": inst.tmax,
                "max_route_over_tmax": over,
                "paths": paths,
            }
        )
        table.add_row(
            name,
            f"{literature[name]:g}",
            f"{res.plan.score:g}" if res.optimal else f"{res.plan.score:g}..{res.bound:g}",
            "optimal" if res.optimal else "time limit",
            f"{wall:.1f}",
            " | ".join(" ".join(map(str, p)) for p in paths),
        )
    console.print(table)
    targets = [
        target(f"{r['instance']}: proven optimal", float(r["optimal"]), 1.0, "bool", ">=")
        for r in rows
    ]
    out = write_results(
        "route_exact", quick=args.quick, targets=targets, instances=rows, machine_info=machine()
    )
    console.print(f"wrote {out}")
    if not args.quick:
        doc = json.loads(out.read_text())
        write_proofs(rows, args.data, doc["how"], doc["when_utc"])
        console.print(f"wrote {PROOFS_DOC}")


def tour_lengths(path: Path, tours: list[list[int]]) -> list[tuple[float, float]]:
    """Each tour's length (exact Euclidean distances in float64, summed leg by leg in the
    tour's order) and score, from the instance file (row k after the header is node k)."""
    rows = [ln.split() for ln in path.read_text().splitlines()[3:] if ln.strip()]
    xy = [(float(r[0]), float(r[1])) for r in rows]
    score = [float(r[2]) for r in rows]
    out = []
    for tour in tours:
        length = sum(math.dist(xy[a], xy[b]) for a, b in itertools.pairwise(tour))
        out.append((length, sum(score[k] for k in tour)))
    return out


def write_proofs(rows: list[dict], data: Path, how: str, when_utc: str) -> None:
    """Write docs/routing_proofs.md: the model and, per instance, the optimal tours."""
    lines = [
        "# Proven optima of three TOP instances",
        "",
        "Written by `bench/route_exact.py` from `bench/results/route_exact.json`"
        f" (made by `{how}` at {when_utc}); do not edit by hand.",
        "",
        "The Chao–Golden–Wasil team orienteering instances p1.3.h, p1.3.o and p2.3.h are"
        " listed with best-known scores that no solver of ours reaches, with any seed or time"
        " limit. With exact Euclidean distances (no rounding) their optima are lower, and"
        " these are the proofs. `bench/route.py` scores these three against the optima and"
        " reports the gap to the literature value beside it.",
        "",
        "## The model and the solver",
        "",
        "The single-commodity flow formulation of the team orienteering problem"
        " (`tests/routing/_exact.py`), solved to optimality by HiGHS' branch and cut"
        " through `scipy.optimize.milp`:",
        "",
        "- binary `x[a,b]`: a drone flies arc a → b; at most m arcs leave the start; each"
        " node's in-degree equals its out-degree equals its visit variable `y[c]` ≤ 1;",
        "- continuous `f[a,b]`: the battery left before flying a → b, at most Tmax less the"
        " direct time from the start to a, at least the arc time plus the direct time from b"
        " to the end, dropping by the arc time at each node (this forbids sub-tours);",
        "- for m = 1, pairs of nodes that no order fits into one route are never both visited;",
        "- maximise the sum of visited scores.",
        "",
        "Arc times are scaled by 1 − 1e-9 and Tmax by 1 + 1e-9 before solving, so the MIP's"
        " tolerances can only enlarge the feasible set: its optimum (the *bound* below) is an"
        " upper bound on the true optimum. Every route of the answer is then re-checked in"
        " float64; the answer is optimal when its score equals the bound and every route"
        " fits.",
        "",
        "## Re-check a tour",
        "",
        "Row k of the instance file (after its 3 header lines) is node k; node 0 is the start"
        " and the last node the end. A tour's length is the sum of `math.dist` over its legs;"
        " it must be at most Tmax, and the score is the sum of the third column over the"
        " nodes visited.",
        "",
    ]
    for r in rows:
        path = data / SETS[r["instance"].split(".")[0]] / r["instance"]
        lengths = tour_lengths(path, r["paths"])
        status = "optimal" if r["optimal"] else "not proven (time limit)"
        lines += [
            f"## {r['instance']}",
            "",
            f"- literature best-known: {r['literature']:g}; proven optimum: {r['score']:g}"
            f" (bound {r['bound']:g}, {status}, {r['time_s']:.1f} s)",
            f"- Tmax = {r['tmax']!r}",
            "",
            "| tour (node indices) | length (float64) | Tmax − length | score |",
            "|---|---|---|---|",
        ]
        for tour, (length, score) in zip(r["paths"], lengths, strict=True):
            nodes = " → ".join(map(str, tour))
            lines.append(f"| {nodes} | {length!r} | {r['tmax'] - length:.3e} | {score:g} |")
        total = sum(s for _, s in lengths)
        if total != r["score"]:
            raise SystemExit(f"{r['instance']}: tours score {total:g}, the JSON {r['score']:g}")
        lines += ["", f"Sum of the tours' scores: {total:g}.", ""]
    PROOFS_DOC.write_text("\n".join(lines))


if __name__ == "__main__":
    main()
