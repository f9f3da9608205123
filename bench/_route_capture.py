"""The routing problems the scheduler poses, captured from a scheduling run (for route_sizes).

:func:`capture` runs the city-scale scheduling simulation (``experiments.scheduling``, the
real parking city when the shared data is there, else the synthetic one) with the
router replaced by a recorder that keeps each take-off's problem and then routes it as
usual. The scheduler offers ``max_candidates`` cells (here 400, the largest size the
benchmark needs); the benchmark cuts each problem to smaller sizes as the scheduler's
own cut would (``routing.rounds.top_cells``). The run is deterministic: the city is
seeded and the router has an iteration budget (``route_iterations``), so the same
command gives the same problems, which :func:`check_manifest` verifies by checksum.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from skyquery.routing import RoutingProblem

DATA_DIR = Path(__file__).resolve().parent / "data" / "route"
MANIFEST = DATA_DIR / "manifest.json"
#: City seeds of the captured runs: seed 0 is the tune split, the others the report split.
CITY_SEEDS: tuple[int, ...] = (0, 1, 2)
#: Take-offs kept per run (0-based, in the order the scheduler routes them): one in the
#: first simulated day, when most cells still have a priority (up to 400 candidates), and
#: two in the second, when the forecasts have a day of observations behind them.
TAKEOFFS: tuple[int, ...] = (20, 36, 44)
#: The scheduling run: fleet, policy, length and the scheduler's candidate cut.
RUN = {
    "n_drones": 2,
    "rates": "ForecastRates",
    "duration_s": 1.5 * 86400,
    "warmup_s": 86400.0,
    "eval_step_s": 7200.0,
    "max_candidates": 400,
}


def file_name(city_seed: int, takeoff: int) -> str:
    """The captured problem's file name in ``bench/data/route``."""
    return f"city{city_seed}_takeoff{takeoff}.json"


def sha256(path: Path) -> str:
    """The file's SHA-256, hex."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def capture(out_dir: Path = DATA_DIR) -> dict[str, Any]:
    """Run the scheduler per city seed, write the kept take-offs' problems and a manifest."""
    import skyquery.experiments.scheduling.sim as sim
    from skyquery.experiments.scheduling.cities import load_city, parking_available

    out_dir.mkdir(parents=True, exist_ok=True)
    city = "parking" if parking_available() else "synthetic"
    files: dict[str, str] = {}
    real_solve = sim.solve
    for seed in CITY_SEEDS:
        truth = load_city(city, seed=seed)
        seen: list[RoutingProblem] = []

        def recorder(
            problem: RoutingProblem, *args: Any, seen: list[RoutingProblem] = seen, **kw: Any
        ) -> Any:
            seen.append(problem)
            return real_solve(problem, *args, **kw)

        sim.solve = recorder  # type: ignore[assignment]
        try:
            sim.simulate(truth, sim.ScheduleParams(seed=seed, **RUN))  # type: ignore[arg-type]
        finally:
            sim.solve = real_solve
        for t in TAKEOFFS:
            if t >= len(seen):
                raise SystemExit(f"city seed {seed}: {len(seen)} take-offs, expected > {t}")
            path = out_dir / file_name(seed, t)
            path.write_text(json.dumps(seen[t].to_dict(), indent=None) + "\n")
            files[path.name] = sha256(path)
    manifest = {
        "what": "routing problems posed by the scheduler at take-off (bench/_route_capture.py)",
        "how": "python bench/route_sizes.py --capture",
        "city": city,
        "city_seeds": list(CITY_SEEDS),
        "takeoffs": list(TAKEOFFS),
        "run": RUN,
        "sha256": files,
    }
    MANIFEST.write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def check_manifest() -> dict[str, Any]:
    """The manifest, after checking every listed file against its checksum."""
    if not MANIFEST.exists():
        raise SystemExit(f"expected {MANIFEST}; run python bench/route_sizes.py --capture")
    manifest: dict[str, Any] = json.loads(MANIFEST.read_text())
    for name, digest in manifest["sha256"].items():
        got = sha256(DATA_DIR / name)
        if got != digest:
            raise SystemExit(f"{name}: expected sha256 {digest}, got {got}")
    return manifest


def load(city_seed: int, takeoff: int) -> RoutingProblem:
    """A captured problem."""
    return RoutingProblem.from_json(DATA_DIR / file_name(city_seed, takeoff))
