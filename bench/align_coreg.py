"""Claim: co-registered over earlier flights, the fast method reaches 0.3 m, the floor set
by the GPS bias averaged over the map's flight time.

K flights with independent GPS/compass seeds survey the same area of the simulated city
(set-up: ``bench/_align.py``); flight k is aligned against the global groups built by
flights 1..k-1 (and adds its own). Afterwards every flight is re-aligned (its first
minute) against a frozen copy of the final map. Next to each median is the floor set by
the GPS bias, ``1.5 * sqrt(2 tau / T) * 1.18`` m for T seconds of earlier flight time (the
variance of a T-second mean of a Gauss-Markov process is about sigma^2 2 tau / T; 1.18
turns a per-axis std into a radial median), and the exact floor for flights of the given
lengths. Frames are rendered directly at 480 x 270 (1080p at scale 0.25), aligned at
``--fps`` (2).

Targets: the last flight's median error against the earlier flights' map, and the median
over all flights re-aligned against the final map, each <= 0.3 m.

Usage: ``python bench/align_coreg.py [--quick] [--flights K] [--flight-min M]
[--first-min F] [--fps R]``. The full run is 8 x 20 min; it writes
bench/results/align_coreg.json and .png, any other size align_coreg_<K>x<M>.json and .png
(the sizes are also under "settings" in the JSON).
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np

import _align as al
from _common import target
from skyquery.align import GlobalGroups
from skyquery.sim.render import paper_camera

#: The full run's sizes: 8 flights of 20 minutes (the paper's setting).
FULL_FLIGHTS, FULL_FLIGHT_MIN = 8, 20.0


def coregistration(
    quick: bool,
    n_flights: int | None = None,
    flight_min: float | None = None,
    first_min: float | None = None,
    fps: float = 2.0,
) -> dict[str, Any]:
    """K flights over one area, each aligned against the map of the earlier ones.

    Flight 1 (the long flight) lasts ``first_min`` minutes, the others ``flight_min``
    (both 20 in the full run, the paper's setting).
    """
    n_flights = n_flights or (3 if quick else 8)
    secs = 60.0 * flight_min if flight_min else (45.0 if quick else 1200.0)
    first_s = 60.0 * first_min if first_min else secs
    durations = [first_s] + [secs] * (n_flights - 1)
    realign_s = 20.0 if quick else 60.0
    intr = paper_camera(0.25)
    groups = GlobalGroups()
    res: dict[str, Any] = {
        "flights": n_flights,
        "seconds_per_flight": secs,
        "seconds_first_flight": first_s,
        "frame_rate_fps": fps,
        "render": f"{intr.width_px}x{intr.height_px} rendered directly, processed at scale 1 "
        "(= 1080p at scale 0.25)",
        "area_m": al.AREA_R,
        "realign_seconds": realign_s,
        "gps_sigma_m": al.GPS_SIGMA_M,
        "gps_tau_s": al.GPS_TAU_S,
        "per_flight": [],
        "realigned": [],
    }
    flights = []
    biases: list[tuple[float, float]] = []
    for k in range(n_flights):
        fl = al.make_flight(
            f"F{k + 1}", al.AREA_R, durations[k], fps, 401 + k, intr, al.START_T + k * 86400.0
        )
        flights.append(fl)
        d = al.run(al.make_aligner("direct", fl, 1.0), fl, fl.no_images())
        a = al.make_aligner("fast", fl, 1.0, groups)
        f = al.run(a, fl)
        est = math.degrees(a.compass.value_rad)
        yaw_err = [
            math.remainder(x.yaw_rad - p.yaw_rad, 2 * math.pi)
            for x, p in zip(fl.fixes, fl.truth, strict=True)
        ]
        true = -math.degrees(float(np.median(yaw_err)))
        biases.append(al.mean_gps_bias_m(fl))
        w = np.asarray(durations[: max(k, 1)])
        map_bias = np.average(np.asarray(biases[: max(k, 1)]), axis=0, weights=w)
        row = {
            "flight": k + 1,
            "earlier_flights": k,
            "seconds": durations[k],
            "map_seconds": sum(durations[:k]),
            "floor_m": al.gps_floor_m(sum(durations[:k])) if k else None,
            "floor_exact_m": al.gps_floor_exact_m(durations[:k]) if k else None,
            "gps_mean_bias_m": list(biases[-1]),
            # This draw's floor: how far the mean bias of the map's flights is from 0.
            "map_mean_bias_norm_m": float(np.hypot(*map_bias)),
            "fast_median_m": f["median_m"],
            "fast_p90_m": f["p90_m"],
            "fast_ok_frac": f["ok_frac"],
            "fast_ms_per_frame": f["ms_per_frame"],
            "direct_median_m": d["median_m"],
            "direct_p90_m": d["p90_m"],
            "compass_bias_est_deg": est,
            "compass_bias_true_deg": true,
            "global_groups": len(groups),
        }
        res["per_flight"].append(row)
        print(f"[coreg] {row}", flush=True)
    final = groups
    n_re = int(realign_s * fps)
    for fl in flights:
        a = al.make_aligner("fast", fl, 1.0, copy.deepcopy(final))
        f = al.run(a, fl, fl.frames(n_re))
        res["realigned"].append(
            {"flight": fl.name, "median_m": f["median_m"], "p90_m": f["p90_m"], "n": f["n"]}
        )
    errs = [r["median_m"] for r in res["realigned"]]
    res["realigned_median_m"] = float(np.median(errs))
    res["realigned_floor_m"] = al.gps_floor_m(sum(durations))
    res["realigned_floor_exact_m"] = al.gps_floor_exact_m(durations)
    res["realigned_map_mean_bias_norm_m"] = float(
        np.hypot(*np.average(np.asarray(biases), axis=0, weights=durations))
    )
    return res


def coreg_panel(a: Any, co: dict[str, Any]) -> None:
    """Fast, direct and re-aligned errors per flight against the map's GPS bias and floor."""
    pf = co["per_flight"]
    k = [r["flight"] for r in pf]
    a.plot(k, [r["fast_median_m"] for r in pf], "o-", label="fast median (vs map of 1..k-1)")
    a.plot(k, [r["fast_p90_m"] for r in pf], "o:", label="fast p90")
    a.plot(k, [r["direct_median_m"] for r in pf], "s--", label="direct median")
    for key, style, label in (
        ("floor_m", "k-", "GPS-bias floor 1.5 sqrt(2 tau/T) 1.18"),
        ("floor_exact_m", "k--", "floor, exact Gauss-Markov mean"),
    ):
        rows = [r for r in pf if r[key] is not None]
        a.plot([r["flight"] for r in rows], [r[key] for r in rows], style, lw=0.8, label=label)
    a.plot(
        k,
        [r["map_mean_bias_norm_m"] for r in pf],
        "x",
        color="k",
        label="|mean GPS bias of the map's flights| (this draw)",
    )
    a.plot(
        range(1, len(co["realigned"]) + 1),
        [r["median_m"] for r in co["realigned"]],
        "d-",
        label="re-aligned against final map",
    )
    a.axhline(0.3, color="grey", lw=0.8, ls=":")
    a.set_xlabel(
        f"flight k (flight 1: {co['seconds_first_flight'] / 60:.0f} min, "
        f"others {co['seconds_per_flight'] / 60:.0f} min)"
    )
    a.set_ylabel("ground error (m)")
    a.set_title("co-registration over flights")
    a.legend(fontsize=7)


def plot_coreg(doc: dict[str, Any], path: Path) -> None:
    """Fast's median and p90 per flight against the map's mean GPS bias and its floor."""
    co = doc["coregistration"]
    fig, a = al.subplots(1, (8, 4.8))
    coreg_panel(a, co)
    a.set_yscale("log")
    a.set_title(
        f"co-registration, {co['flights']} x {co['seconds_per_flight'] / 60:.0f} min "
        f"at {co['frame_rate_fps']:g} fps"
    )
    al.save_figure(fig, path, dpi=110)


def coreg_targets(co: dict[str, Any]) -> list[dict[str, Any]]:
    """The 0.3 m targets: the last flight against the earlier ones' map, and re-aligned."""
    last = co["per_flight"][-1]
    return [
        target(
            f"fast median error, flight {last['flight']} against the map of "
            f"{last['earlier_flights']} earlier flights ({last['map_seconds'] / 60:.0f} min)",
            last["fast_median_m"],
            0.3,
            "m",
        ),
        target(
            f"fast median error, all {co['flights']} flights re-aligned against the final map",
            co["realigned_median_m"],
            0.3,
            "m",
        ),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 flights of 45 s (about a minute).")
    ap.add_argument("--flights", type=int, default=None, help="Flights (8).")
    ap.add_argument("--flight-min", type=float, default=None, help="Minutes per flight (20).")
    ap.add_argument("--first-min", type=float, default=None, help="Minutes of flight 1 (20).")
    ap.add_argument("--fps", type=float, default=2.0, help="Frame rate aligned (2).")
    args = ap.parse_args()
    c0 = time.perf_counter()
    co = coregistration(args.quick, args.flights, args.flight_min, args.first_min, args.fps)
    al.print_table(
        "co-registration: flight k against the map of flights 1..k-1",
        ("k", "direct med", "fast med", "fast p90", "floor", "exact", "|map bias|", "compass"),
        (
            (
                str(f["flight"]),
                f"{f['direct_median_m']:.2f}",
                f"{f['fast_median_m']:.2f}",
                f"{f['fast_p90_m']:.2f}",
                "-" if f["floor_m"] is None else f"{f['floor_m']:.2f}",
                "-" if f["floor_exact_m"] is None else f"{f['floor_exact_m']:.2f}",
                f"{f['map_mean_bias_norm_m']:.2f}",
                f"{f['compass_bias_est_deg']:+.2f} / {f['compass_bias_true_deg']:+.2f}",
            )
            for f in co["per_flight"]
        ),
    )
    print(
        "re-aligned against the final map: "
        + ", ".join(f"{r['median_m']:.2f}" for r in co["realigned"])
        + f" (floor {co['realigned_floor_m']:.2f})"
    )
    full = (co["flights"], co["seconds_per_flight"]) == (FULL_FLIGHTS, 60.0 * FULL_FLIGHT_MIN)
    full = full and co["seconds_first_flight"] == co["seconds_per_flight"]
    name = (
        "align_coreg"
        if args.quick or full
        else f"align_coreg_{co['flights']}x{co['seconds_per_flight'] / 60:g}"
    )
    doc = {
        "settings": {
            "flights": co["flights"],
            "flight_min": co["seconds_per_flight"] / 60.0,
            "first_min": co["seconds_first_flight"] / 60.0,
            "fps": args.fps,
        },
        "coregistration": co,
    }
    al.finish(name, args.quick, coreg_targets(co), doc, plot_coreg, c0)


if __name__ == "__main__":
    main()
