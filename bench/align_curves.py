"""Claim: on the paper's speed-accuracy figure, the fast method improves on GPS alone at
every resolution, and optical flow is what makes it fast.

All four methods (``direct``, ``fast``, ``fast-no-flow``, ``ortho-sift``; see
``bench/_align.py`` for the set-up and the error metric) on three flights -- a survey of
area A, the same survey of A again by another flight (aligned against A's global groups)
and a survey of area B -- with frames rendered directly at several resolutions (quoted as a
scale of 1920 x 1080) and processed at scale 1. The methods run al.interleaved on each flight
(chunks of 15 frames, the order rotating: ``time_interleaved`` of ``tests/align/_timing.py``),
so each frame is rendered once and all methods see the same machine load.

Targets, per resolution: the fast method's median error (median over the three flights)
at most DirectGeoRef's (GPS and compass alone), and the fast method at least 2x as fast as
itself without optical flow. The fast / ortho-sift speed ratio on these rendered frames is
reported beside them; the 1080p speed claim is ``bench/align_speed.py``'s.

Usage: ``python bench/align_curves.py [--quick]``. Writes bench/results/align_curves.json
and align_curves.png.
"""

from __future__ import annotations

import argparse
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


def curves(quick: bool) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """All methods, three flights, frames rendered at several resolutions.

    The four methods run al.interleaved (chunks of 15 frames, the order rotating), so each
    frame is rendered once and all methods see the same machine load.
    """
    secs = 6.0 if quick else 12.0
    res = (0.125, 0.25) if quick else (0.125, 0.25, 0.5)
    rows = []
    ratios = []
    for r1080 in res:
        intr = paper_camera(r1080)
        fa1 = al.make_flight("A", al.AREA_A, secs, 5.0, 201, intr, al.START_T)
        fa2 = al.make_flight("A again", al.AREA_A, secs, 5.0, 202, intr, al.START_T + 86400.0)
        fb = al.make_flight("B", al.AREA_B, secs, 5.0, 203, intr, al.START_T + 2 * 86400.0)
        maps = {m: GlobalGroups() for m in al.METHODS if m.startswith("fast")}
        timings: dict[str, list[al.LaneTiming]] = {m: [] for m in al.METHODS}
        for fl in (fa1, fa2, fb):
            if fl is fb:
                maps = {m: GlobalGroups() for m in maps}
            aligners = {m: al.make_aligner(m, fl, 1.0, maps.get(m)) for m in al.METHODS}
            # A chunk is held while its lanes run; the renderer reuses its buffer.
            frames = ((k, t, img.copy(), fix) for k, t, img, fix in fl.frames())
            out, raw = al.interleaved(fl, aligners, frames, 15)
            for m in al.METHODS:
                timings[m].append(raw[m])
                rows.append(
                    {
                        "method": m,
                        "flight": fl.name,
                        "width_px": intr.width_px,
                        "scale_1080p": r1080,
                        **al.summary(out[m]),
                    }
                )
        pooled = {m: al.pool_timings(timings[m]) for m in al.METHODS}
        sel = [r for r in rows if r["scale_1080p"] == r1080]
        ratios.append(
            {
                "scale_1080p": r1080,
                "fps": {m: 1000.0 / pooled[m].ms_per_frame() for m in al.METHODS},
                "median_m": {
                    m: float(np.median([r["median_m"] for r in sel if r["method"] == m]))
                    for m in al.METHODS
                },
                "fast_over_ortho": al.chunk_ratio(pooled["ortho-sift"], pooled["fast"]),
                "fast_over_no_flow": al.chunk_ratio(pooled["fast-no-flow"], pooled["fast"]),
                "no_flow_over_ortho": al.chunk_ratio(pooled["ortho-sift"], pooled["fast-no-flow"]),
            }
        )
    return rows, ratios


def plot(doc: dict[str, Any], path: Path) -> None:
    """Speed against error per method (flight 'A again'), and the speed ratios."""
    rows, ratios = doc["curves"], doc["curve_ratios"]
    fig, ax = al.subplots(2, (12, 4.8))
    al.speed_accuracy_panel(
        ax[0],
        [r for r in rows if r["flight"] == "A again"],
        lambda r: f"{r['width_px']}px",
        "frames/s (label: rendered width)",
        "speed-accuracy, flight 'A again' (ortho-sift: error-free orthoimage)",
    )
    a = ax[1]
    sc = [r["scale_1080p"] for r in ratios]
    for key, style, label in (
        ("fast_over_ortho", "o-", "fast / ortho-sift"),
        ("fast_over_no_flow", "s--", "fast / fast-no-flow"),
    ):
        a.plot(sc, [r[key]["median"] for r in ratios], style, label=label)
    a.axhline(1.0, color="grey", lw=0.8, ls=":")
    a.set_xscale("log", base=2)
    a.set_xlabel("rendered resolution (scale of 1920x1080)")
    a.set_ylabel("speed ratio (per-chunk median)")
    a.set_title("speed ratios on rendered frames")
    a.legend(fontsize=8)
    al.save_figure(fig, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="A reduced run (under a minute).")
    args = ap.parse_args()
    c0 = time.perf_counter()
    rows, ratios = curves(args.quick)
    al.print_table(
        "speed-accuracy (rendered at each resolution, processed at scale 1)",
        ("method", "flight", "width", "median m", "p90 m", "fps", "ok"),
        ((r["method"], r["flight"], str(r["width_px"]), f"{r['median_m']:.2f}",
          f"{r['p90_m']:.2f}", f"{r['fps']:.1f}", f"{r['ok_frac']:.2f}") for r in rows),
    )  # fmt: skip
    targets = []
    for r in ratios:
        s = r["scale_1080p"]
        targets += [
            target(
                f"fast / direct median error, rendered at scale {s:g}",
                r["median_m"]["fast"] / r["median_m"]["direct"],
                1.0,
                "ratio",
                "<=",
            ),
            target(
                f"fast / fast-no-flow speed, rendered at scale {s:g} (per-chunk median)",
                r["fast_over_no_flow"]["median"],
                2.0,
                "x",
                ">=",
            ),
        ]
    doc = {"curves": rows, "curve_ratios": ratios}
    al.finish("align_curves", args.quick, targets, doc, plot, c0)


if __name__ == "__main__":
    main()
