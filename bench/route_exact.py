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
Writes bench/results/route_exact.json.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "routing"))
from _exact import solve_exact
from rich.console import Console
from rich.table import Table

from _common import machine, target, write_results
from skyquery.routing import read_instance

ROOT = Path(__file__).resolve().parents[1]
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
    args = ap.parse_args()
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


if __name__ == "__main__":
    main()
