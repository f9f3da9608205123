"""Claim: over a long flight from an empty map, the fast method's error does not grow and
its memory stays flat.

One 20-minute flight over the simulated city (set-up: ``bench/_align.py``), frames rendered
at 480 x 270 and aligned at 2 fps from an empty map: the per-minute median error of the
fast method and of DirectGeoRef, and the process's peak RSS minute by minute (this script
runs alone in its process, so the RSS is the aligner's and the renderer's).

Targets: the last quarter's median error at most the first quarter's (fast), and the peak
RSS growth after minute 5 at most 64 MiB.

Usage: ``python bench/align_long.py [--quick] [--minutes M] [--fps R]``. Writes
bench/results/align_long.json and align_long.png.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _align as al
from _common import target
from skyquery.align import GlobalGroups
from skyquery.sim.render import paper_camera


def long_flight(quick: bool, minutes: float | None = None, fps: float = 2.0) -> dict[str, Any]:
    """One long flight from an empty map: per-minute error and the peak RSS minute by minute."""
    secs = 60.0 * minutes if minutes else (60.0 if quick else 1200.0)
    intr = paper_camera(0.25)
    fl = al.make_flight("L", al.AREA_R, secs, fps, 400, intr, al.START_T - 86400.0)
    d = al.run(al.make_aligner("direct", fl, 1.0), fl, fl.no_images())
    a = al.make_aligner("fast", fl, 1.0, GlobalGroups())
    mon: list[dict[str, float]] = []
    per_min = int(60 * fps)

    def tick(i: int) -> None:
        if (i + 1) % per_min == 0:
            mon.append(
                {
                    "minute": (i + 1) / per_min,
                    "peak_rss_mb": al.peak_rss_mb(),
                    "global_groups": float(len(a.groups)),
                    "stable_groups": float(len(a.stable)),
                }
            )
            print(f"[long] {mon[-1]}", flush=True)

    f = al.run(a, fl, tick=tick)
    fq, lq = al.quarters(f["err"])
    dfq, dlq = al.quarters(d["err"])
    return {
        "seconds": secs,
        "frame_rate_fps": fps,
        "render": f"{intr.width_px}x{intr.height_px}, processed at scale 1",
        "gps_mean_bias_m": list(al.mean_gps_bias_m(fl)),
        "fast_per_minute_median_m": al.per_minute(f, fl.t[0]),
        "direct_per_minute_median_m": al.per_minute(d, fl.t[0]),
        "fast_first_quarter_median_m": fq,
        "fast_last_quarter_median_m": lq,
        "direct_first_quarter_median_m": dfq,
        "direct_last_quarter_median_m": dlq,
        "fast_median_m": f["median_m"],
        "fast_p90_m": f["p90_m"],
        "fast_ms_per_frame": f["ms_per_frame"],
        "direct_median_m": d["median_m"],
        "monitor": mon,
        "peak_rss_mb": al.peak_rss_mb(),
    }


def plot(doc: dict[str, Any], path: Path) -> None:
    """Per-minute error of both methods; peak RSS and global groups by minute."""
    lf = doc["long_flight"]
    fig, ax = al.subplots(2, (12, 4.5))
    a = ax[0]
    a.plot(lf["fast_per_minute_median_m"], "o-", label="fast")
    a.plot(lf["direct_per_minute_median_m"], "s--", label="direct")
    a.set_xlabel("minute of the long flight")
    a.set_ylabel("median ground error (m)")
    a.set_title(f"error over a {lf['seconds'] / 60:.0f}-minute flight")
    a.legend()
    a = ax[1]
    mon = lf["monitor"]
    if mon:
        a.plot([m["minute"] for m in mon], [m["peak_rss_mb"] for m in mon], "o-", color="C3")
        a.set_ylabel("peak RSS (MiB)", color="C3")
        b = a.twinx()
        b.plot([m["minute"] for m in mon], [m["global_groups"] for m in mon], "s--", color="C0")
        b.set_ylabel("global groups", color="C0")
    a.set_xlabel("minute of the long flight")
    a.set_title("memory over the long flight")
    al.save_figure(fig, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="A 1-minute flight.")
    ap.add_argument("--minutes", type=float, default=None, help="Flight minutes (20).")
    ap.add_argument("--fps", type=float, default=2.0, help="Frame rate aligned (2).")
    args = ap.parse_args()
    c0 = time.perf_counter()
    lf = long_flight(args.quick, args.minutes, args.fps)
    print(
        f"long flight ({lf['seconds']:.0f} s) per-minute median, fast: "
        + ", ".join(f"{v:.2f}" for v in lf["fast_per_minute_median_m"])
        + "; direct: "
        + ", ".join(f"{v:.2f}" for v in lf["direct_per_minute_median_m"])
    )
    mon = lf["monitor"]
    rss_growth = mon[-1]["peak_rss_mb"] - mon[min(4, len(mon) - 1)]["peak_rss_mb"] if mon else 0.0
    targets = [
        target(
            f"long flight ({lf['seconds'] / 60:.0f} min): last-quarter / first-quarter "
            "median error (fast)",
            lf["fast_last_quarter_median_m"] / lf["fast_first_quarter_median_m"],
            1.0,
            "ratio",
            "<=",
        ),
        target("long flight: peak RSS growth after minute 5", rss_growth, 64.0, "MiB", "<="),
    ]
    doc = {"settings": {"minutes": lf["seconds"] / 60.0, "fps": args.fps}, "long_flight": lf}
    al.finish("align_long", args.quick, targets, doc, plot, c0)


if __name__ == "__main__":
    main()
