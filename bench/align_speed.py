"""Claim: the fast method aligns 1080p video at >= 30 frames/s and >= 10x faster than
OrthoimageSIFT; quoted at equal resolution, at equal speed and at equal accuracy.

A 1920 x 1080, 30 fps clip of the simulated city (set-up: ``bench/_align.py``) is encoded
to H.264 and decoded with PyAV; only the aligners' ``push`` calls are timed, on decoded
frames. At each processing scale the methods take the same decoded chunks of 30 frames in
turn, the order rotating from chunk to chunk, so that all see the same machine load; the
speed ratio is the median of the per-chunk ratios, quoted with its quartiles and the load
average, at every scale (**equal processing resolution**). OrthoimageSIFT has no temporal
state and takes every 5th frame; its orthoimage is rendered from the simulator's
error-free basemap, so its error is only its matching error, and it is the more accurate
method at every scale (the fast method's floor is the averaged GPS bias:
``bench/align_coreg.py``).

Beside the equal-resolution ratio, from the same runs (every method at every scale):

* **equal speed**: for each OrthoimageSIFT setting, the most accurate fast setting that is
  at least as fast, and the two errors;
* **equal accuracy**: for each OrthoimageSIFT setting, the fastest fast setting whose
  median error is at most OrthoimageSIFT's, and the speed ratio; "not reached" when no
  setting is that accurate (then the target, >= 10x at OrthoimageSIFT's most accurate
  setting, is not met: a value of 0).

A cProfile of the fast method, in a separate untimed pass, goes to
``bench/results/align_profile.txt``.

Usage: ``python bench/align_speed.py [--quick]``. Writes bench/results/align_speed.json,
align_speed.png and align_profile.txt.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "align"))

import cv2
import numpy as np
from _timing import chunk_ratio
from rich.console import Console
from rich.table import Table

from _align import (
    AREA_A,
    METHODS,
    START_T,
    _summary,
    interleaved,
    make_aligner,
    make_flight,
    print_targets,
)
from _common import results_path, target, write_results
from skyquery.flight.video import open_frames
from skyquery.sim.render import VideoWriter, paper_camera

#: Frames per interleaving chunk at 1080p (one second of video), and OrthoimageSIFT's
#: sampling: it has no temporal state, so every 5th frame times it without changing it.
CHUNK_1080P = 30
ORTHO_EVERY = 5


def speed_1080p(
    quick: bool,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], str, dict[str, float]]:
    """Encode a 1080p 30 fps clip, decode it, time the methods interleaved at several scales.

    Per scale all methods push the same decoded chunks of 30 frames in turn (the order
    rotating); OrthoimageSIFT takes every 5th frame, fast-no-flow (temporal state, slow)
    the first 60 (20 in --quick). The cProfile of the fast method is a separate, untimed
    pass (a profiler inflates the time it watches).
    """
    intr = paper_camera(1.0)
    secs = 3.0 if quick else 10.0
    scales = (0.25, 0.5) if quick else (0.25, 0.5, 1.0)
    fl = make_flight("A 1080p", AREA_A, secs, 30.0, 211, intr, START_T)
    rows: list[dict[str, Any]] = []
    ratios: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "video.mp4"
        with VideoWriter(path, intr.width_px, intr.height_px, 30.0) as w:
            for _, _, img, _ in fl.frames():
                w.write(img)

        def decoded() -> Iterator[tuple[int, float, np.ndarray, Any]]:
            with open_frames(path) as src:
                for fr in src.iter_frames():
                    k = fr.frame_idx
                    yield k, float(fl.t[k]), fr.image, fl.fixes[k]

        for scale in scales:
            methods = [m for m in METHODS if m != "direct" or scale == scales[0]]
            aligners = {m: make_aligner(m, fl, scale) for m in methods}
            out, raw = interleaved(
                fl,
                aligners,
                decoded(),
                CHUNK_1080P,
                every={"ortho-sift": ORTHO_EVERY},
                limit={"fast-no-flow": 20 if quick else 60},
            )
            for m in methods:
                rows.append({"method": m, "scale_1080p": scale, **_summary(out[m])})
            ratios.append(
                {
                    "scale_1080p": scale,
                    "fast_over_ortho": chunk_ratio(raw["ortho-sift"], raw["fast"]),
                    "fast_over_no_flow": chunk_ratio(raw["fast-no-flow"], raw["fast"]),
                    "load_avg": out["fast"]["load_avg"],
                }
            )
            print(f"[speed] scale {scale}: {ratios[-1]}", flush=True)
        a = make_aligner("fast", fl, 0.25)
        prof = cProfile.Profile()
        for k, t, img, fix in decoded():
            prof.enable()
            a.push(k, t, img, fix)
            prof.disable()
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("cumulative").print_stats(25)
        timings = {k: float(v) for k, v in a.timings.items()}
        timings["frames"] = float(a.n_frames)
        timings["key_frames"] = float(a.n_key_frames)
    return rows, ratios, s.getvalue(), timings


def equal_speed_and_accuracy(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per OrthoimageSIFT setting, the fast method at equal speed and at equal accuracy.

    Equal speed: the most accurate fast setting with fps >= OrthoimageSIFT's. Equal
    accuracy: the fastest fast setting with median error <= OrthoimageSIFT's (None when no
    setting reaches it).
    """
    fast = [r for r in rows if r["method"] == "fast"]
    out = []
    for o in sorted((r for r in rows if r["method"] == "ortho-sift"), key=lambda r: r["fps"]):
        quick_enough = [f for f in fast if f["fps"] >= o["fps"]]
        accurate = [f for f in fast if f["median_m"] <= o["median_m"]]
        at_speed = min(quick_enough, key=lambda f: f["median_m"]) if quick_enough else None
        at_acc = max(accurate, key=lambda f: f["fps"]) if accurate else None
        out.append(
            {
                "ortho_scale_1080p": o["scale_1080p"],
                "ortho_fps": o["fps"],
                "ortho_median_m": o["median_m"],
                "equal_speed": None
                if at_speed is None
                else {
                    "fast_scale_1080p": at_speed["scale_1080p"],
                    "fast_fps": at_speed["fps"],
                    "fast_median_m": at_speed["median_m"],
                    "error_ratio_fast_over_ortho": at_speed["median_m"] / o["median_m"],
                },
                "equal_accuracy": None
                if at_acc is None
                else {
                    "fast_scale_1080p": at_acc["scale_1080p"],
                    "fast_fps": at_acc["fps"],
                    "fast_median_m": at_acc["median_m"],
                    "speed_ratio_fast_over_ortho": at_acc["fps"] / o["fps"],
                },
                "fast_best_median_m": min(f["median_m"] for f in fast),
            }
        )
    return out


def plot(doc: dict[str, Any], path: Path) -> None:
    """Speed-accuracy of every method at 1080p, the ratios by scale, the time breakdown."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(17, 4.8))
    a = ax[0]
    for m in METHODS:
        pts = sorted((r for r in doc["speed_1080p"] if r["method"] == m),
                     key=lambda r: r["scale_1080p"])  # fmt: skip
        a.plot([r["fps"] for r in pts], [r["median_m"] for r in pts], "o-", label=m)
        for r in pts:
            a.annotate(f"x{r['scale_1080p']:g}", (r["fps"], r["median_m"]), fontsize=7)
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("frames/s on decoded 1080p (label: processing scale)")
    a.set_ylabel("median ground error (m)")
    a.set_title("1080p: speed against accuracy")
    a.legend(fontsize=8)
    a = ax[1]
    sr = doc["speed_1080p_ratios"]
    sc = [r["scale_1080p"] for r in sr]
    med = np.array([r["fast_over_ortho"]["median"] for r in sr])
    lo = np.array([r["fast_over_ortho"]["q25"] for r in sr])
    hi = np.array([r["fast_over_ortho"]["q75"] for r in sr])
    a.errorbar(sc, med, yerr=[med - lo, hi - med], fmt="o-", capsize=3,
               label="fast / ortho-sift (per-chunk median, IQR)")  # fmt: skip
    a.plot(sc, [r["fast_over_no_flow"]["median"] for r in sr], "s--",
           label="fast / fast-no-flow")  # fmt: skip
    a.axhline(10.0, color="grey", lw=0.8, ls=":")
    a.set_xscale("log", base=2)
    a.set_xlabel("processing resolution (scale of 1920x1080)")
    a.set_ylabel("speed ratio")
    a.set_title("speed ratio at equal resolution")
    a.legend(fontsize=8)
    a = ax[2]
    # "keyframe" is the whole key-frame step; "sift", "bias" and "link" are parts of it.
    names = {"keyframe": "keyframe (all)", "sift": "  sift", "bias": "  bias", "link": "  link"}
    st = {
        names.get(k, k): v
        for k, v in doc["fast_timings_s"].items()
        if k not in ("frames", "key_frames")
    }
    a.barh(list(st), [1000 * v / max(doc["fast_timings_s"]["frames"], 1) for v in st.values()])
    a.set_xlabel("ms per frame (1080p decoded, scale 0.25)")
    a.set_title("where the fast method's time goes")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="A reduced run (under a minute).")
    args = ap.parse_args()
    c0 = time.perf_counter()
    speed, speed_ratios, prof_text, timings = speed_1080p(args.quick)
    equal = equal_speed_and_accuracy(speed)
    con = Console()
    t = Table(title="1920x1080 decoded frames, methods interleaved per 30-frame chunk")
    for col in ("method", "scale", "frames", "ms/frame (q25-q75)", "fps", "median m", "p90 m"):
        t.add_column(col)
    for r in speed:
        t.add_row(
            r["method"],
            f"{r['scale_1080p']:g}",
            str(r["n"]),
            f"{r['ms_per_frame']:.2f} ({r['ms_per_frame_q25']:.2f}-{r['ms_per_frame_q75']:.2f})",
            f"{r['fps']:.1f}",
            f"{r['median_m']:.2f}",
            f"{r['p90_m']:.2f}",
        )
    con.print(t)
    t = Table(title="fast / ortho-sift speed ratio per chunk at 1080p (equal resolution)")
    for col in ("scale", "median", "q25-q75", "min-max", "of medians", "load avg"):
        t.add_column(col)
    for r in speed_ratios:
        fo = r["fast_over_ortho"]
        t.add_row(
            f"{r['scale_1080p']:g}",
            f"{fo['median']:.1f}",
            f"{fo['q25']:.1f}-{fo['q75']:.1f}",
            f"{fo['min']:.1f}-{fo['max']:.1f}",
            f"{fo['of_medians']:.1f}",
            f"{r['load_avg'][0][0]:.1f} -> {r['load_avg'][1][0]:.1f}",
        )
    con.print(t)
    t = Table(title="fast against each ortho-sift setting: equal speed, equal accuracy")
    for col in ("ortho scale", "ortho fps / m", "fast at >= its speed", "fast at <= its error"):
        t.add_column(col)
    for e in equal:
        s, a = e["equal_speed"], e["equal_accuracy"]
        t.add_row(
            f"{e['ortho_scale_1080p']:g}",
            f"{e['ortho_fps']:.1f} / {e['ortho_median_m']:.3f}",
            "none as fast" if s is None else
            f"x{s['fast_scale_1080p']:g}: {s['fast_fps']:.0f} fps, {s['fast_median_m']:.3f} m "
            f"({s['error_ratio_fast_over_ortho']:.1f}x the error)",
            f"not reached (fast's best {e['fast_best_median_m']:.3f} m)" if a is None else
            f"x{a['fast_scale_1080p']:g}: {a['speed_ratio_fast_over_ortho']:.1f}x as fast",
        )  # fmt: skip
    con.print(t)
    sp = {(r["method"], r["scale_1080p"]): r for r in speed}
    most_accurate = min(equal, key=lambda e: e["ortho_median_m"])
    acc = most_accurate["equal_accuracy"]
    targets = [
        target(
            "fast fps at 1920x1080 after decode (scale 0.25)",
            sp[("fast", 0.25)]["fps"],
            30.0,
            "fps",
            ">=",
        ),
        *[
            target(
                f"fast / ortho-sift speed at 1080p decoded, scale {r['scale_1080p']:g} "
                "(equal resolution, median of per-chunk ratios)",
                r["fast_over_ortho"]["median"],
                10.0,
                "x",
                ">=",
            )
            for r in speed_ratios
        ],
        target(
            "fast / ortho-sift speed at equal accuracy (ortho-sift's most accurate setting, "
            f"{most_accurate['ortho_median_m']:.3f} m; 0 = no fast setting that accurate)",
            0.0 if acc is None else acc["speed_ratio_fast_over_ortho"],
            10.0,
            "x",
            ">=",
        ),
    ]
    print_targets(targets)
    results_path("align_profile", ".txt").write_text(
        "cProfile of FastAligner.push on 1920x1080 decoded frames (scale 0.25), "
        "sorted by cumulative time\n\n" + prof_text
    )
    doc = {
        "speed_1080p": speed,
        "speed_1080p_ratios": speed_ratios,
        "equal_speed_and_accuracy": equal,
        "opencv_threads": cv2.getNumThreads(),
        "fast_timings_s": timings,
        "profile_file": "align_profile.txt",
        "notes": [
            "ortho-sift's orthoimage is rendered from the simulator's error-free basemap, so "
            "its error is matching error only; fast's error is bounded below by the averaged "
            "GPS bias, so in simulation no fast setting reaches ortho-sift's accuracy "
            "without a reference (the equal-accuracy target is then 0: not met)."
        ],
    }
    out = write_results("align_speed", quick=args.quick, targets=targets,
                        wall_s=time.perf_counter() - c0, **doc)  # fmt: skip
    plot(doc, results_path("align_speed", ".png"))
    con.print(f"wrote {out} in {time.perf_counter() - c0:.0f} s")


if __name__ == "__main__":
    main()
