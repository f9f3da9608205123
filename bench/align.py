"""Claim: the paper's fast alignment beats GPS, converges over flights, and runs in real time.

Simulated flights over the procedural city (world seed 1) with the simulator's default
GPS/compass/baro noise; the error of a pose is the ground-position error (metres) of a
5 x 5 grid of image points projected with it against the true pose
(:func:`skyquery.align.ground_error_m`), per frame the grid mean, then median and p90.

1. **Speed-accuracy curves** (the paper's alignment figure): all four methods (``direct``,
   ``fast``, ``fast-no-flow``, ``ortho-sift``) on three flights -- a survey of area A, the
   same survey of A again by another flight (aligned against A's global groups) and a
   survey of area B -- at several processing resolutions. Frames are rendered in memory
   (960 x 540); the scales are quoted relative to 1920 x 1080.
2. **Speed at 1080p**: a 1920 x 1080, 30 fps clip is encoded to H.264 and decoded with
   PyAV; only the aligners' ``push`` calls are timed, on decoded frames, side by side in
   one run. A cProfile of the fast method goes to ``bench/results/align_profile.txt``.
3. **Error over a 20-minute flight** (repeated survey loops), in one-minute bins.
4. **Error against the number of earlier flights over the same region**: flights with
   independent GPS and compass errors survey the same area; the global groups persist
   from flight to flight, so each flight is aligned to what all earlier ones saw.

Usage: ``python bench/align.py [--quick]``. Writes bench/results/align.json and align.png.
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
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rich.console import Console
from rich.table import Table

from _common import machine, results_path, target, write_results
from skyquery.align import (
    AlignParams,
    DirectGeoRef,
    FastAligner,
    GlobalGroups,
    OrthoimageSIFT,
    TelemetryFix,
    fixes_for_frames,
    frame_errors_m,
)
from skyquery.align.ortho import orthoimage
from skyquery.flight.video import open_frames
from skyquery.geo.camera import Camera, Intrinsics, Pose
from skyquery.sim import DroneParams, Renderer, RenderParams, Route, World, WorldParams
from skyquery.sim.drone import Trajectory, simulate_telemetry
from skyquery.sim.render import VideoWriter, paper_camera

WORLD_SEED = 1
START_T = 1715695200.0
AREA_A = (-100.0, -60.0, 100.0, 60.0)
AREA_B = (150.0, -200.0, 330.0, -90.0)
AREA_C = (-90.0, 90.0, 90.0, 190.0)
METHODS = ("direct", "fast", "fast-no-flow", "ortho-sift")

_WORLD: World | None = None


def world() -> World:
    """The shared simulated city."""
    global _WORLD
    if _WORLD is None:
        _WORLD = World(WorldParams(seed=WORLD_SEED))
    return _WORLD


@dataclass
class SimFlight:
    """A simulated flight: true poses, telemetry fixes per frame, and a frame renderer."""

    name: str
    intr: Intrinsics
    t: np.ndarray
    truth: list[Pose]
    fixes: list[TelemetryFix]
    seed: int

    def frames(self) -> Iterator[tuple[int, float, np.ndarray, TelemetryFix]]:
        """Render the frames in memory, in order (the renderer reuses its buffer)."""
        r = Renderer(world(), self.intr, RenderParams(seed=self.seed))
        for k, p in enumerate(self.truth):
            yield k, float(self.t[k]), r.render(p, t_s=float(self.t[k]), frame_idx=k), self.fixes[k]

    def bounds_m(self, margin_m: float = 60.0) -> tuple[float, float, float, float]:
        """The area the flight sees, with a margin."""
        x = np.array([p.x_m for p in self.truth])
        y = np.array([p.y_m for p in self.truth])
        return (
            float(x.min() - margin_m),
            float(y.min() - margin_m),
            float(x.max() + margin_m),
            float(y.max() + margin_m),
        )


def make_flight(
    name: str,
    area: tuple[float, float, float, float],
    seconds: float,
    fps: float,
    seed: int,
    intr: Intrinsics,
    start_t: float,
    spacing_m: float = 40.0,
) -> SimFlight:
    """A looping lawnmower survey of ``area`` with its own telemetry noise (``seed``)."""
    route = Route(Route.lawnmower(area, spacing_m).waypoints_m, loop=True)
    traj = Trajectory(route, DroneParams())
    tel, _ = simulate_telemetry(traj, world().region, seconds + 1.0, start_t, seed=seed)
    t_rel = np.arange(int(seconds * fps)) / fps
    s = traj.sample(t_rel)
    truth = [
        Pose(float(s.x_m[k]), float(s.y_m[k]), float(s.h_m[k]), float(s.yaw_rad[k]))
        for k in range(len(t_rel))
    ]
    t = start_t + t_rel
    return SimFlight(name, intr, t, truth, fixes_for_frames(tel, world().region, t), seed)


def make_aligner(
    method: str, flight: SimFlight, scale: float, groups: GlobalGroups | None = None
) -> Any:
    """An aligner of ``method`` at processing ``scale`` (relative to the flight's frames)."""
    params = AlignParams(scale=scale, use_flow=method != "fast-no-flow")
    if method == "direct":
        return DirectGeoRef(flight.intr, params)
    if method == "ortho-sift":
        gsd = Camera(flight.intr.scaled(scale), flight.truth[0]).ground_sample_distance_m()
        img, H = orthoimage(world(), flight.bounds_m(), gsd)
        return OrthoimageSIFT(flight.intr, img, H, params)
    return FastAligner(flight.intr, params, groups)


def run(
    aligner: Any,
    flight: SimFlight,
    frames: Iterator[tuple[int, float, np.ndarray, TelemetryFix]] | None = None,
    hook: Callable[[bool], None] | None = None,
) -> dict[str, Any]:
    """Push every frame, timing only ``push``/``close``; errors against the truth."""
    out = []
    busy = 0.0
    for k, t, img, fix in frames if frames is not None else flight.frames():
        if hook:
            hook(True)
        c = time.perf_counter()
        out.append(aligner.push(k, t, img, fix))
        busy += time.perf_counter() - c
        if hook:
            hook(False)
    c = time.perf_counter()
    aligner.close()
    busy += time.perf_counter() - c
    idx = [f.frame_idx for f in out]
    H = np.stack([f.H_img_to_world for f in out])
    err = frame_errors_m(flight.intr, H, [flight.truth[k] for k in idx])
    return {
        "err": err,
        "t": np.array([f.t for f in out]),
        "median_m": float(np.nanmedian(err)),
        "p90_m": float(np.nanpercentile(err, 90)),
        "fps": len(out) / busy,
        "ms_per_frame": 1000.0 * busy / len(out),
        "ok_frac": float(np.mean([f.reason == "ok" for f in out])),
        "n": len(out),
    }


def _summary(r: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in r.items() if k not in ("err", "t")}


# ----- 1. speed-accuracy curves --------------------------------------------------------
def curves(quick: bool) -> list[dict[str, Any]]:
    """All methods, three flights, several processing scales."""
    intr = paper_camera(0.5)
    secs = 12.0 if quick else 120.0
    scales = (0.5, 1.0) if quick else (0.25, 0.5, 1.0)
    fa1 = make_flight("A", AREA_A, secs, 5.0, 201, intr, START_T)
    fa2 = make_flight("A again", AREA_A, secs, 5.0, 202, intr, START_T + 86400.0)
    fb = make_flight("B", AREA_B, secs, 5.0, 203, intr, START_T + 2 * 86400.0)
    rows = []
    for scale in scales:
        for method in METHODS:
            groups = GlobalGroups() if method.startswith("fast") else None
            for fl in (fa1, fa2, fb):
                if fl is fb and groups is not None:
                    groups = GlobalGroups()
                a = make_aligner(method, fl, scale, groups)
                r = run(a, fl)
                rows.append(
                    {
                        "method": method,
                        "flight": fl.name,
                        "scale": scale,
                        "scale_1080p": 0.5 * scale,
                        **_summary(r),
                    }
                )
    return rows


# ----- 2. speed at 1080p on decoded frames ---------------------------------------------
def speed_1080p(quick: bool) -> tuple[list[dict[str, Any]], str, dict[str, float]]:
    """Encode a 1080p 30 fps clip, decode it, time each method's push on the frames."""
    intr = paper_camera(1.0)
    secs = 4.0 if quick else 30.0
    fl = make_flight("A 1080p", AREA_A, secs, 30.0, 211, intr, START_T)
    rows: list[dict[str, Any]] = []
    prof_text = ""
    timings: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "video.mp4"
        with VideoWriter(path, intr.width_px, intr.height_px, 30.0) as w:
            for _, _, img, _ in fl.frames():
                w.write(img)
        limit = {"fast": None, "direct": None, "fast-no-flow": 30, "ortho-sift": 30}
        for method in ("fast", "direct", "fast-no-flow", "ortho-sift"):
            n = limit[method] if quick else None
            a = make_aligner(method, fl, 0.25)
            prof = cProfile.Profile() if method == "fast" else None

            def hook(on: bool, prof: cProfile.Profile | None = prof) -> None:
                if prof is not None:
                    (prof.enable if on else prof.disable)()

            def decoded(n: int | None = n) -> Iterator[tuple[int, float, np.ndarray, Any]]:
                with open_frames(path) as src:
                    for fr in src.iter_frames():
                        if n is not None and fr.frame_idx >= n:
                            return
                        k = fr.frame_idx
                        yield k, float(fl.t[k]), fr.image, fl.fixes[k]

            r = run(a, fl, decoded(), hook)
            rows.append({"method": method, "scale_1080p": 0.25, **_summary(r)})
            if prof is not None:
                s = io.StringIO()
                pstats.Stats(prof, stream=s).sort_stats("cumulative").print_stats(25)
                prof_text = s.getvalue()
                timings = {k: float(v) for k, v in a.timings.items()}
                timings["frames"] = float(a.n_frames)
                timings["key_frames"] = float(a.n_key_frames)
    return rows, prof_text, timings


# ----- 3. error over a 20-minute flight ------------------------------------------------
def long_flight(quick: bool) -> dict[str, Any]:
    """Fast and direct over a long repeated survey, error in one-minute bins."""
    intr = paper_camera(0.25)
    secs = 90.0 if quick else 1200.0
    fl = make_flight("C long", AREA_C, secs, 3.0, 221, intr, START_T)
    out: dict[str, Any] = {"seconds": secs}
    for method in ("direct", "fast"):
        r = run(make_aligner(method, fl, 1.0), fl)
        minute = ((r["t"] - fl.t[0]) // 60.0).astype(int)
        bins = [float(np.nanmedian(r["err"][minute == m])) for m in range(int(minute.max()) + 1)]
        out[method] = {"per_minute_median_m": bins, **_summary(r)}
        q = max(len(r["err"]) // 4, 1)
        out[method]["first_quarter_median_m"] = float(np.nanmedian(r["err"][:q]))
        out[method]["last_quarter_median_m"] = float(np.nanmedian(r["err"][-q:]))
    return out


# ----- 4. error against the number of earlier flights ----------------------------------
def over_flights(quick: bool) -> dict[str, Any]:
    """Independent flights over one area; the fast method keeps the global groups."""
    intr = paper_camera(0.25)
    n_flights = 3 if quick else 8
    secs = 30.0 if quick else 300.0
    area = (-60.0, -40.0, 60.0, 40.0)
    groups = GlobalGroups()
    res: dict[str, Any] = {"seconds_per_flight": secs, "area_m": area, "flights": []}
    for k in range(n_flights):
        fl = make_flight(f"R{k}", area, secs, 5.0, 301 + k, intr, START_T + k * 86400.0)
        d = run(make_aligner("direct", fl, 1.0), fl)
        a = make_aligner("fast", fl, 1.0, groups)
        f = run(a, fl)
        res["flights"].append(
            {
                "earlier_flights": k,
                "direct_median_m": d["median_m"],
                "direct_p90_m": d["p90_m"],
                "fast_median_m": f["median_m"],
                "fast_p90_m": f["p90_m"],
                "fast_ok_frac": f["ok_frac"],
                "compass_bias_est_deg": math.degrees(a.compass.value_rad),
                "global_groups": len(groups),
            }
        )
    return res


def plot(doc: dict[str, Any], path: Path) -> None:
    """Four panels: curves, per-minute error, error vs earlier flights, profile stages."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(12, 9))
    a = ax[0, 0]
    for m in METHODS:
        pts = [r for r in doc["curves"] if r["method"] == m and r["flight"] == "A again"]
        pts.sort(key=lambda r: r["scale"])
        a.plot([r["fps"] for r in pts], [r["median_m"] for r in pts], "o-", label=m)
        for r in pts:
            a.annotate(f"{r['scale_1080p']:g}", (r["fps"], r["median_m"]), fontsize=7)
    a.set_xscale("log")
    a.set_xlabel("frames/s (960x540 frames; label: scale rel. 1080p)")
    a.set_ylabel("median ground error (m)")
    a.set_title("speed-accuracy, flight 'A again'")
    a.legend()
    a = ax[0, 1]
    lf = doc["long_flight"]
    for m in ("direct", "fast"):
        a.plot(lf[m]["per_minute_median_m"], "o-", label=m)
    a.set_xlabel("minute of flight")
    a.set_ylabel("median ground error (m)")
    a.set_title(f"error over a {lf['seconds'] / 60:.0f}-minute flight")
    a.legend()
    a = ax[1, 0]
    fl = doc["over_flights"]["flights"]
    a.plot([f["earlier_flights"] for f in fl], [f["fast_median_m"] for f in fl], "o-", label="fast")
    a.plot(
        [f["earlier_flights"] for f in fl],
        [f["direct_median_m"] for f in fl],
        "s--",
        label="direct",
    )
    a.axhline(0.3, color="grey", lw=0.8, ls=":")
    a.set_xlabel("earlier flights over the same region")
    a.set_ylabel("median ground error (m)")
    a.set_title("co-registration over flights")
    a.legend()
    a = ax[1, 1]
    st = {k: v for k, v in doc["fast_timings_s"].items() if k not in ("frames", "key_frames")}
    a.barh(list(st), [1000 * v / max(doc["fast_timings_s"]["frames"], 1) for v in st.values()])
    a.set_xlabel("ms per frame (1080p, scale 0.25)")
    a.set_title("where the fast method's time goes")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="A reduced run (under two minutes).")
    args = ap.parse_args()
    q = args.quick
    c0 = time.perf_counter()
    cur = curves(q)
    speed, prof_text, timings = speed_1080p(q)
    lf = long_flight(q)
    of = over_flights(q)
    con = Console()
    t = Table(title="speed-accuracy (960x540 frames)")
    for col in ("method", "flight", "scale 1080p", "median m", "p90 m", "fps", "ok"):
        t.add_column(col)
    for r in cur:
        t.add_row(
            r["method"],
            r["flight"],
            f"{r['scale_1080p']:g}",
            f"{r['median_m']:.2f}",
            f"{r['p90_m']:.2f}",
            f"{r['fps']:.1f}",
            f"{r['ok_frac']:.2f}",
        )
    con.print(t)
    t = Table(title="1920x1080 decoded frames, scale 0.25")
    for col in ("method", "frames", "fps", "ms/frame", "median m"):
        t.add_column(col)
    for r in speed:
        t.add_row(
            r["method"],
            str(r["n"]),
            f"{r['fps']:.1f}",
            f"{r['ms_per_frame']:.1f}",
            f"{r['median_m']:.2f}",
        )
    con.print(t)
    t = Table(title="error against earlier flights over the same region")
    for col in ("earlier", "direct median", "fast median", "fast p90", "compass est deg"):
        t.add_column(col)
    for f in of["flights"]:
        t.add_row(
            str(f["earlier_flights"]),
            f"{f['direct_median_m']:.2f}",
            f"{f['fast_median_m']:.2f}",
            f"{f['fast_p90_m']:.2f}",
            f"{f['compass_bias_est_deg']:+.2f}",
        )
    con.print(t)
    con.print(
        f"long flight ({lf['seconds']:.0f} s) per-minute median, fast: "
        + ", ".join(f"{v:.2f}" for v in lf["fast"]["per_minute_median_m"])
        + "; direct: "
        + ", ".join(f"{v:.2f}" for v in lf["direct"]["per_minute_median_m"])
    )

    sp = {r["method"]: r for r in speed}
    last = of["flights"][-1]
    first = of["flights"][0]
    repeat = {(r["method"], r["scale"]): r for r in cur if r["flight"] == "A again"}
    fast_q = repeat[("fast", 1.0)]["median_m"]
    ortho_q = repeat[("ortho-sift", 1.0)]["median_m"]
    targets = [
        target(
            f"fast median error after {last['earlier_flights']} earlier flights (60 m)",
            last["fast_median_m"],
            0.3,
            "m",
            "<=",
        ),
        target(
            "fast error after the last flight / after the first",
            last["fast_median_m"] / first["fast_median_m"],
            1.0,
            "ratio",
            "<=",
        ),
        target(
            "long flight: last-quarter / first-quarter median error (fast)",
            lf["fast"]["last_quarter_median_m"] / lf["fast"]["first_quarter_median_m"],
            1.0,
            "ratio",
            "<=",
        ),
        target(
            "fast fps at 1920x1080 after decode (scale 0.25)",
            sp["fast"]["fps"],
            30.0,
            "fps",
            ">=",
        ),
        target(
            "fast / ortho-sift speed at 1080p, scale 0.25",
            sp["fast"]["fps"] / sp["ortho-sift"]["fps"],
            10.0,
            "x",
            ">=",
        ),
        target(
            "fast median / ortho-sift median, repeat flight, scale 0.5 of 1080p",
            fast_q / ortho_q,
            1.0,
            "ratio",
            "<=",
        ),
    ]
    doc_extra = {
        "curves": cur,
        "speed_1080p": speed,
        "fast_timings_s": timings,
        "long_flight": lf,
        "over_flights": of,
        "wall_s": time.perf_counter() - c0,
        "profile_file": "align_profile.txt",
    }
    results_path("align_profile", ".txt").write_text(
        "cProfile of FastAligner.push on 1920x1080 decoded frames (scale 0.25), "
        "sorted by cumulative time\n\n" + prof_text
    )
    out = write_results("align", quick=q, targets=targets, **doc_extra)
    plot({**doc_extra, "machine": machine()}, results_path("align", ".png"))
    t = Table(title="targets")
    for col in ("target", "value", "goal", "met"):
        t.add_column(col)
    for g in targets:
        t.add_row(g["name"], f"{g['value']:.3g}", f"{g['compare']} {g['goal']:g}", str(g["met"]))
    con.print(t)
    con.print(f"wrote {out} in {time.perf_counter() - c0:.0f} s")


if __name__ == "__main__":
    main()
