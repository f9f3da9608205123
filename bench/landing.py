"""Claim: precision landing on the pad's ArUco marker ends within 0.10 m (median) of the pad.

Two measurements, each on fixed seeds:

1. **Detection on real imagery, by altitude.** The real marker images of
   ``telemetry/aruco_landing/markers/`` (ARUCO_MIP_36h12 ids 12 and 36, printed 0.5 m wide)
   are warped into real aerial imagery (two Toledo nadir photos, the Aukerman orthomosaic,
   and the two real dusk frames of a pad from 23 m and 32 m) as the real DJI Mini SE lens
   (its OpenCV calibration, 1280 x 720, with distortion) sees them from each altitude:
   perspective (tilt up to 8 degrees), blur, motion blur, low light (gain down to 0.25),
   noise and JPEG (``tests/fleet/_aruco_rig.py``). A detection counts when the marker is
   found and its offset is within 0.25 m of the truth; the rate and the median offset error
   are reported per altitude.
2. **Closed loop.** From 10 m over the pad's GPS position with 2 m (RMS) of GPS error and
   gusts (mean wind 3.4 m/s, gusts 0.8 m/s RMS, 3 s correlation), the simulated vehicle
   (``skyquery.fleet.physics.SimVehicle``) lands three ways on the same seeds
   (``skyquery.fleet.landing_sim``): ``precision`` (our loop: frames rendered from the true
   pose, detect_marker, LandingController, velocity commands in GUIDED), ``gps`` (the
   autopilot's LAND on GPS alone, the baseline) and ``autopilot`` (LAND fed LANDING_TARGET
   from every detection: the autopilot's own precision landing). The landing error is the
   distance from the true touchdown point to the pad's true centre.

The controller's gains and thresholds were tuned on vehicle seeds 0-49 (``tune``); the
targets are on seeds 100-149 (``report``), flown once the settings were fixed. Both splits
are in the JSON.

Usage: ``python bench/landing.py [--quick]``. Writes bench/results/landing.json and
landing.png. ``--quick`` flies 4 seeds per split and 4 frames per altitude.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from _common import results_path, target, write_results
from skyquery.fleet.aruco import detect_marker
from skyquery.fleet.downcam import DownwardCamera
from skyquery.fleet.landing import LandingParams
from skyquery.fleet.landing_sim import METHODS, LandingResult, LandingRunParams, fly_landing
from skyquery.sim.world import World, WorldParams

ROOT = Path(__file__).resolve().parents[1]
WORLD_SEED = 0
TUNE_SEEDS = range(0, 50)
REPORT_SEEDS = range(100, 150)
ALTITUDES_M = (5.0, 10.0, 15.0, 20.0, 23.0, 25.0, 28.0, 32.0, 36.0, 40.0)
#: A detection counts when its offset is this close to the truth.
DETECT_TOL_M = 0.25


def _shared_data() -> Path:
    env = os.environ.get("SKYQUERY_SHARED_DATA")
    return Path(env) if env else ROOT.parent / "shared" / "data"


def detection_by_altitude(n_per_alt: int, progress: Progress) -> list[dict[str, Any]]:
    """The real-imagery detection rate and offset error at each altitude."""
    from fleet._aruco_rig import Rig, RigParams

    rig = Rig(_shared_data())
    rows = []
    task = progress.add_task("real-imagery detection", total=len(ALTITUDES_M) * n_per_alt)
    for alt in ALTITUDES_M:
        rng = np.random.default_rng([2026, int(alt * 10)])
        errs: list[float] = []
        found = 0
        for _ in range(n_per_alt):
            s = rig.sample(alt, rng)
            fix = detect_marker(s.image_bgr, s.camera, s.alt_m, s.spec)
            if fix is not None:
                e = math.hypot(fix.east_m - s.true_east_m, fix.north_m - s.true_north_m)
                errs.append(e)
                found += e <= DETECT_TOL_M
            progress.advance(task)
        side_px = RigParams().side_m * rig.intrinsics.fx / alt
        rows.append(
            {
                "alt_m": alt,
                "samples": n_per_alt,
                "rate": found / n_per_alt,
                "median_offset_error_m": float(np.median(errs)) if errs else None,
                "marker_side_px": side_px,
            }
        )
    return rows


def fly_split(
    cam: DownwardCamera,
    seeds: range | list[int],
    methods: tuple[str, ...],
    landing: LandingParams,
    run: LandingRunParams,
    progress: Progress,
    name: str,
) -> dict[str, list[LandingResult]]:
    """Every method on every seed of a split."""
    out: dict[str, list[LandingResult]] = {m: [] for m in methods}
    task = progress.add_task(f"landings, {name}", total=len(seeds) * len(methods))
    for seed in seeds:
        for m in methods:
            out[m].append(fly_landing(cam, seed, m, run=run, landing=landing))
            progress.advance(task)
    return out


def summary(results: list[LandingResult]) -> dict[str, Any]:
    """Median, p95 and max error; how many landed; durations."""
    e = np.array([r.error_m for r in results], dtype=float)
    ok = e[np.isfinite(e)]
    return {
        "runs": len(results),
        "landed": int(sum(r.landed for r in results)),
        "median_m": float(np.median(ok)) if len(ok) else math.nan,
        "p95_m": float(np.percentile(ok, 95)) if len(ok) else math.nan,
        "max_m": float(ok.max()) if len(ok) else math.nan,
        "median_duration_s": float(np.median([r.duration_s for r in results])),
        "median_gps_offset_m": float(np.median([r.gps_offset_m for r in results])),
    }


def _per_run(results: list[LandingResult]) -> list[dict[str, Any]]:
    return [
        {
            "seed": r.seed,
            "error_m": r.error_m,
            "touchdown_m": list(r.touchdown_m),
            "landed": r.landed,
            "duration_s": round(r.duration_s, 2),
            "gps_offset_m": r.gps_offset_m,
            "frames": r.frames,
            "fixes": r.fixes,
            "states": [s for _, s in r.states],
        }
        for r in results
    ]


def plot(
    detection: list[dict[str, Any]], report: dict[str, list[LandingResult]], path: Path
) -> None:
    """Detection rate by altitude; error CDFs; touchdown scatter (report split)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"precision": "tab:green", "autopilot": "tab:blue", "gps": "tab:red"}
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.8))
    alts = [d["alt_m"] for d in detection]
    ax[0].plot(alts, [100 * d["rate"] for d in detection], "o-", color="k")
    ax[0].set_xlabel("altitude (m)")
    ax[0].set_ylabel("detected within 0.25 m (%)")
    ax[0].set_title("real imagery, 0.5 m marker, 1280x720 (DJI Mini SE)")
    ax[0].set_ylim(-5, 105)
    ax[0].grid(alpha=0.3)
    for m, res in report.items():
        e = np.sort([r.error_m for r in res if r.landed])
        ax[1].step(e, np.arange(1, len(e) + 1) / len(e), where="post", color=colours[m], label=m)
        xy = np.array([r.touchdown_m for r in res if r.landed])
        if len(xy):
            ax[2].scatter(xy[:, 0], xy[:, 1], s=12, color=colours[m], label=m, alpha=0.8)
    ax[1].axvline(0.10, color="k", ls="--", lw=0.8, label="0.10 m target")
    ax[1].set_xscale("log")
    ax[1].set_xlabel("landing error (m)")
    ax[1].set_ylabel("fraction of landings")
    ax[1].set_title(f"landing error CDF, seeds {REPORT_SEEDS.start}-{REPORT_SEEDS.stop - 1}")
    ax[1].legend()
    ax[1].grid(alpha=0.3, which="both")
    ax[2].add_patch(plt.Rectangle((-0.5, -0.5), 1.0, 1.0, fill=False, color="k", lw=0.8))
    ax[2].set_aspect("equal")
    ax[2].set_xlabel("east of the pad's centre (m)")
    ax[2].set_ylabel("north (m)")
    ax[2].set_title("touchdown points (the square: the 1 m marker)")
    ax[2].legend(loc="upper right")
    ax[2].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--quick", action="store_true", help="4 seeds per split, 4 frames per altitude."
    )
    args = ap.parse_args()
    n_seeds = 4 if args.quick else 50
    n_alt = 4 if args.quick else 40
    tune = list(TUNE_SEEDS)[:n_seeds]
    report_seeds = list(REPORT_SEEDS)[:n_seeds]
    landing, run = LandingParams(), LandingRunParams()
    t0 = time.perf_counter()
    cam = DownwardCamera(World(WorldParams(seed=WORLD_SEED)))
    with Progress() as progress:
        detection = detection_by_altitude(n_alt, progress)
        tuned = fly_split(cam, tune, ("precision", "gps"), landing, run, progress, "tune")
        report = fly_split(cam, report_seeds, METHODS, landing, run, progress, "report")
    total_s = time.perf_counter() - t0

    con = Console()
    t = Table(title="real-imagery detection by altitude (0.5 m marker, 1280x720)")
    for c in ("altitude m", "marker px", "rate", "median offset error m"):
        t.add_column(c)
    for d in detection:
        med = d["median_offset_error_m"]
        t.add_row(
            f"{d['alt_m']:.0f}",
            f"{d['marker_side_px']:.0f}",
            f"{d['rate']:.2f}",
            "-" if med is None else f"{med:.3f}",
        )
    con.print(t)
    sums = {
        "tune": {m: summary(r) for m, r in tuned.items()},
        "report": {m: summary(r) for m, r in report.items()},
    }
    t = Table(title="landing error from 10 m, 2 m GPS error, gusts")
    for c in ("split", "method", "runs", "landed", "median m", "p95 m", "max m", "median s"):
        t.add_column(c)
    for split, by_m in sums.items():
        for m, s in by_m.items():
            t.add_row(
                split,
                m,
                str(s["runs"]),
                str(s["landed"]),
                f"{s['median_m']:.3f}",
                f"{s['p95_m']:.3f}",
                f"{s['max_m']:.3f}",
                f"{s['median_duration_s']:.1f}",
            )
    con.print(t)
    rp = sums["report"]
    ratio = rp["gps"]["median_m"] / rp["precision"]["median_m"]
    print(f"GPS-only / precision median error: {ratio:.1f}x; total {total_s:.0f} s")

    plot(detection, report, results_path("landing", ".png"))
    low = next(d for d in detection if d["alt_m"] == 10.0)
    out = write_results(
        "landing",
        quick=args.quick,
        targets=[
            target("precision landing error, median", rp["precision"]["median_m"], 0.10, "m"),
            target("precision landing error, p95", rp["precision"]["p95_m"], 0.25, "m"),
            target(
                "precision landings that touched down",
                rp["precision"]["landed"],
                rp["precision"]["runs"],
                "landings",
                ">=",
            ),
            target("seeded runs on the reported split", len(report_seeds), 50, "runs", ">="),
            target("real-imagery detection rate at 10 m", low["rate"], 0.95, "fraction", ">="),
        ],
        tuned_on=f"vehicle seeds {tune[0]}-{tune[-1]} (world seed {WORLD_SEED})",
        reported_on=f"vehicle seeds {report_seeds[0]}-{report_seeds[-1]} (world seed {WORLD_SEED})",
        setup={
            "start_alt_m": run.start_alt_m,
            "gps_error_m": run.gps_error_m,
            "wind": vars(run.wind),
            "control_hz": run.control_hz,
            "vel_noise_mps": run.vel_noise_mps,
            "camera": cam.intrinsics.to_dict(),
            "landing_params": {k: (vars(v) if k == "pid" else v) for k, v in vars(landing).items()},
        },
        summary=sums,
        gps_over_precision_median=ratio,
        detection_by_altitude=detection,
        detection_tolerance_m=DETECT_TOL_M,
        runs={
            "tune": {m: _per_run(r) for m, r in tuned.items()},
            "report": {m: _per_run(r) for m, r in report.items()},
        },
        total_s=round(total_s, 1),
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
