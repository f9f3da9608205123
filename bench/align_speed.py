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

Beside the equal-resolution ratio, from the same runs (every method at every scale), each
method's speed-accuracy curve is interpolated over its processing scales
(:func:`pareto_front`, :func:`error_at_time`, :func:`time_at_error`): the settings that no
other setting beats on both time and error, linear in log(ms per frame) against log(median
error) between adjacent ones, never extrapolated. Against each setting of one method:

* **equal speed**: the other method's error in the same time per frame;
* **equal accuracy**: the other method's time per frame at the same median error, and the
  speed ratio; "not reached" when no setting of it is that accurate (then the target,
  >= 10x at OrthoimageSIFT's most accurate setting, is not met: a value of 0).

A time beyond a method's slowest setting takes that setting's error (a bound: it has more
time than it needs), and an error above its fastest setting's takes the fastest time (the
speed ratio is then a lower bound); each value says which (``how``).

A cProfile of the fast method, in a separate untimed pass, goes to
``bench/results/align_profile.txt``.

Usage: ``python bench/align_speed.py [--quick]``. Writes bench/results/align_speed.json,
align_speed.png and align_profile.txt.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import math
import pstats
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import cv2
import numpy as np

import _align as al
from _common import command_line, results_path, target
from skyquery.flight.video import open_frames
from skyquery.sim.render import VideoWriter, paper_camera

#: Frames per interleaving chunk at 1080p (one second of video), and OrthoimageSIFT's
#: sampling: it has no temporal state, so every 5th frame times it without changing it.
CHUNK_1080P = 30
ORTHO_EVERY = 5


def speed_1080p(
    quick: bool,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], str, dict[str, float]]:
    """Encode a 1080p 30 fps clip, decode it, time the methods al.interleaved at several scales.

    Per scale all methods push the same decoded chunks of 30 frames in turn (the order
    rotating); OrthoimageSIFT takes every 5th frame, fast-no-flow (temporal state, slow)
    the first 60 (20 in --quick). The cProfile of the fast method is a separate, untimed
    pass (a profiler inflates the time it watches).
    """
    intr = paper_camera(1.0)
    secs = 3.0 if quick else 10.0
    scales = (0.25, 0.5) if quick else (0.25, 0.5, 1.0)
    fl = al.make_flight("A 1080p", al.AREA_A, secs, 30.0, 211, intr, al.START_T)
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
            methods = [m for m in al.METHODS if m != "direct" or scale == scales[0]]
            aligners = {m: al.make_aligner(m, fl, scale) for m in methods}
            out, raw = al.interleaved(
                fl,
                aligners,
                decoded(),
                CHUNK_1080P,
                every={"ortho-sift": ORTHO_EVERY},
                limit={"fast-no-flow": 20 if quick else 60},
            )
            for m in methods:
                rows.append({"method": m, "scale_1080p": scale, **al.summary(out[m])})
            ratios.append(
                {
                    "scale_1080p": scale,
                    "fast_over_ortho": al.chunk_ratio(raw["ortho-sift"], raw["fast"]),
                    "fast_over_no_flow": al.chunk_ratio(raw["fast-no-flow"], raw["fast"]),
                    "load_avg": out["fast"]["load_avg"],
                }
            )
            print(f"[speed] scale {scale}: {ratios[-1]}", flush=True)
        a = al.make_aligner("fast", fl, 0.25)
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


#: How the curves are compared (written into the results).
INTERPOLATION = (
    "each method's (ms per frame, median error) over its processing scales; settings beaten "
    "on both by another dropped (Pareto front: sorted by time, a setting kept only when more "
    "accurate than every faster one); between adjacent settings, linear in log(ms per frame) "
    "against log(median error); never extrapolated: a time beyond the slowest setting takes "
    "its error (a bound), an error above the fastest setting's takes its time (the speed "
    "ratio is then a lower bound), a time below the fastest or an error below the most "
    "accurate setting's is 'not reached'; 'measured' where the value is a setting's own"
)

Point = tuple[float, float]


def pareto_front(points: list[Point]) -> list[Point]:
    """The ``(ms per frame, error)`` settings that no other beats on both, fastest first.

    Examples
    --------
    >>> pareto_front([(4.0, 1.0), (1.0, 3.0), (2.0, 3.5), (8.0, 1.0)])
    [(1.0, 3.0), (4.0, 1.0)]
    """
    out: list[Point] = []
    for ms, err in sorted(points):
        if not out or err < out[-1][1]:
            out.append((ms, err))
    return out


def _log_interp(x: float, x0: float, x1: float, y0: float, y1: float) -> float:
    """``y`` at ``x`` on the straight line through ``(x0, y0)``, ``(x1, y1)`` in log-log."""
    u = (math.log(x) - math.log(x0)) / (math.log(x1) - math.log(x0))
    return math.exp(math.log(y0) + u * (math.log(y1) - math.log(y0)))


def _read_front(front: list[Point], value: float, given: int) -> tuple[float | None, str]:
    """The other coordinate of the front where coordinate ``given`` (0: ms per frame, 1:
    error) is ``value``, and how it was found (see :data:`INTERPOLATION`)."""
    pts = [(p[given], p[1 - given]) for p in front]
    if given == 1:
        pts.reverse()  # by error, ascending
    if value < pts[0][0]:
        return None, "not reached"
    if value > pts[-1][0]:
        return pts[-1][1], ("slowest" if given == 0 else "fastest") + " setting (at most)"
    for x, y in pts:
        if x == value:
            return y, "measured"
    k = max(i for i in range(len(pts)) if pts[i][0] < value)
    (x0, y0), (x1, y1) = pts[k], pts[k + 1]
    return _log_interp(value, x0, x1, y0, y1), "interpolated"


def error_at_time(front: list[Point], ms: float) -> tuple[float | None, str]:
    """The error a method reaches in ``ms`` per frame, and how it was found.

    Examples
    --------
    >>> front = [(1.0, 4.0), (4.0, 1.0)]
    >>> error_at_time(front, 2.0)
    (2.0, 'interpolated')
    >>> error_at_time(front, 9.0)
    (1.0, 'slowest setting (at most)')
    >>> error_at_time(front, 0.5)
    (None, 'not reached')
    """
    return _read_front(front, ms, 0)


def time_at_error(front: list[Point], err: float) -> tuple[float | None, str]:
    """The time per frame a method needs for a median error of ``err``, and how.

    Examples
    --------
    >>> front = [(1.0, 4.0), (4.0, 1.0)]
    >>> time_at_error(front, 2.0)
    (2.0, 'interpolated')
    >>> time_at_error(front, 5.0)
    (1.0, 'fastest setting (at most)')
    >>> time_at_error(front, 0.5)
    (None, 'not reached')
    """
    return _read_front(front, err, 1)


def compare_at(front: list[Point], ms: float, err: float) -> dict[str, Any]:
    """A curve (``front``) against one setting of another method (``ms``, ``err``)."""
    e, e_how = error_at_time(front, ms)
    t, t_how = time_at_error(front, err)
    return {
        "equal_speed": {
            "median_m": e,
            "how": e_how,
            "error_ratio": None if e is None else e / err,
        },
        "equal_accuracy": {
            "ms_per_frame": t,
            "how": t_how,
            "speed_ratio": None if t is None else ms / t,
        },
    }


def equal_speed_and_accuracy(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Fast against every OrthoimageSIFT setting, and OrthoimageSIFT against every fast
    setting, at equal speed and at equal accuracy (see :data:`INTERPOLATION`).

    In each entry, ``error_ratio`` is the curve's error over the setting's, and
    ``speed_ratio`` the setting's time over the curve's (above 1: the curve is faster).
    """

    def setting(r: dict[str, Any]) -> dict[str, Any]:
        keys = ("scale_1080p", "ms_per_frame", "fps", "median_m")
        return {k: r[k] for k in keys}

    by = {m: sorted((r for r in rows if r["method"] == m), key=lambda r: r["scale_1080p"])
          for m in ("fast", "ortho-sift")}  # fmt: skip
    fronts = {m: pareto_front([(r["ms_per_frame"], r["median_m"]) for r in v])
              for m, v in by.items()}  # fmt: skip
    return {
        "interpolation": INTERPOLATION,
        "fronts": {
            m: [{"ms_per_frame": t, "median_m": e} for t, e in f] for m, f in fronts.items()
        },
        "fast_against_ortho": [
            {"ortho": setting(o), **compare_at(fronts["fast"], o["ms_per_frame"], o["median_m"])}
            for o in by["ortho-sift"]
        ],
        "ortho_against_fast": [
            {
                "fast": setting(f),
                **compare_at(fronts["ortho-sift"], f["ms_per_frame"], f["median_m"]),
            }
            for f in by["fast"]
        ],
    }


def plot(doc: dict[str, Any], path: Path) -> None:
    """Speed-accuracy of every method at 1080p, the ratios by scale, the time breakdown."""
    fig, ax = al.subplots(3, (17, 4.8))
    al.speed_accuracy_panel(
        ax[0],
        doc["speed_1080p"],
        lambda r: f"x{r['scale_1080p']:g}",
        "frames/s on decoded 1080p (label: processing scale)",
        "1080p: speed against accuracy",
    )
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
    al.save_figure(fig, path)


def _tables(speed: list[dict[str, Any]], ratios: list[dict[str, Any]],
            equal: dict[str, Any]) -> None:  # fmt: skip
    """The run's three tables on the console."""
    al.print_table(
        "1920x1080 decoded frames, methods interleaved per 30-frame chunk",
        ("method", "scale", "frames", "ms/frame (q25-q75)", "fps", "median m", "p90 m"),
        ((r["method"], f"{r['scale_1080p']:g}", str(r["n"]),
          f"{r['ms_per_frame']:.2f} ({r['ms_per_frame_q25']:.2f}-{r['ms_per_frame_q75']:.2f})",
          f"{r['fps']:.1f}", f"{r['median_m']:.2f}", f"{r['p90_m']:.2f}") for r in speed),
    )  # fmt: skip
    al.print_table(
        "fast / ortho-sift speed ratio per chunk at 1080p (equal resolution)",
        ("scale", "median", "q25-q75", "min-max", "of medians", "load avg"),
        ((f"{r['scale_1080p']:g}", f"{fo['median']:.1f}", f"{fo['q25']:.1f}-{fo['q75']:.1f}",
          f"{fo['min']:.1f}-{fo['max']:.1f}", f"{fo['of_medians']:.1f}",
          f"{r['load_avg'][0][0]:.1f} -> {r['load_avg'][1][0]:.1f}")
         for r in ratios for fo in [r["fast_over_ortho"]]),
    )  # fmt: skip

    def cell(c: dict[str, Any]) -> tuple[str, str]:
        s, a = c["equal_speed"], c["equal_accuracy"]
        return (
            "not reached" if s["median_m"] is None else
            f"{s['median_m']:.3f} m ({s['error_ratio']:.2f}x the error; {s['how']})",
            "not reached" if a["ms_per_frame"] is None else
            f"{a['ms_per_frame']:.2f} ms ({a['speed_ratio']:.1f}x as fast; {a['how']})",
        )  # fmt: skip

    for key, other, title in (
        ("fast_against_ortho", "ortho", "fast against ortho-sift"),
        ("ortho_against_fast", "fast", "ortho-sift against fast"),
    ):
        al.print_table(
            f"{title}: equal speed, equal accuracy (interpolated curve)",
            (f"{other} scale", f"{other} ms / m", "in the same time", "at the same error"),
            ((f"{e[other]['scale_1080p']:g}",
              f"{e[other]['ms_per_frame']:.2f} / {e[other]['median_m']:.3f}", *cell(e))
             for e in equal[key]),
        )  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="A reduced run (under a minute).")
    args = ap.parse_args()
    c0 = time.perf_counter()
    speed, speed_ratios, prof_text, timings = speed_1080p(args.quick)
    equal = equal_speed_and_accuracy(speed)
    _tables(speed, speed_ratios, equal)
    sp = {(r["method"], r["scale_1080p"]): r for r in speed}
    most_accurate = min(equal["fast_against_ortho"], key=lambda e: e["ortho"]["median_m"])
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
            f"{most_accurate['ortho']['median_m']:.3f} m; interpolated fast curve; "
            "0 = no fast setting that accurate)",
            0.0 if acc["speed_ratio"] is None else acc["speed_ratio"],
            10.0,
            "x",
            ">=",
        ),
    ]
    results_path("align_profile", ".txt").write_text(
        "cProfile of FastAligner.push on 1920x1080 decoded frames (scale 0.25), "
        f"sorted by cumulative time; written by {command_line()} at "
        f"{time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}\n\n" + prof_text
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
    al.finish("align_speed", args.quick, targets, doc, plot, c0)


if __name__ == "__main__":
    main()
