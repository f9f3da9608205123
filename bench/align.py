"""Claim: the paper's fast alignment beats GPS, co-registers flights, and runs in real time.

Simulated flights over the procedural city (world seed 1) with the simulator's default
GPS/compass/baro noise (GPS: Gauss-Markov bias 1.5 m per axis, 120 s, plus 0.3 m white
noise; compass: 2.5 degree bias plus 0.5 degree noise). The error of a pose is the
ground-position error (metres) of a 5 x 5 grid of image points projected with it against
the true pose (:func:`skyquery.align.ground_error_m`), per frame the grid mean, then
median and p90.

1. **Speed-accuracy curves** (the paper's alignment figure): all four methods (``direct``,
   ``fast``, ``fast-no-flow``, ``ortho-sift``) on three flights -- a survey of area A, the
   same survey of A again by another flight (aligned against A's global groups) and a
   survey of area B -- with frames rendered directly at several resolutions (quoted as a
   scale of 1920 x 1080) and processed at scale 1. The methods run interleaved on each
   flight (chunks of 15 frames, ``time_interleaved`` of ``tests/align/_timing.py``).
2. **Speed at 1080p**: a 1920 x 1080, 30 fps clip is encoded to H.264 and decoded with
   PyAV; only the aligners' ``push`` calls are timed, on decoded frames. At each
   processing scale the methods take the same decoded chunks of 30 frames in turn, the
   order rotating from chunk to chunk, so that all see the same machine load; the speed
   ratio is the median of the per-chunk ratios, quoted with its quartiles and the load
   average, at every scale (equal processing resolution). OrthoimageSIFT has no temporal
   state and takes every 5th frame; its orthoimage is rendered from the simulator's
   error-free basemap, so its error is only its matching error and it is the more
   accurate method at every scale; the fast method's floor is the averaged GPS bias
   (section 3). A cProfile of the fast method, in a separate untimed pass, goes to
   ``bench/results/align_profile.txt``.
3. **Co-registration over flights** (a second process, beside 1 and 2): K flights
   with independent GPS/compass seeds survey the same area; flight k is aligned against
   the global groups built by flights 1..k-1 (and adds its own). Afterwards every flight
   is re-aligned (its first minutes) against a frozen copy of the final map. Next to
   each median is the floor set by the GPS bias, ``1.5 * sqrt(2 tau / T) * 1.18`` m for
   T seconds of earlier flight time (the variance of a T-second mean of a Gauss-Markov
   process is about sigma^2 2 tau / T; 1.18 turns a per-axis std into a radial median).
4. **The long flight** (a third process): one 20-minute flight from an empty map,
   per-minute median error (fast and direct) and the process's peak RSS minute by minute.

Sizes: ``--flights``, ``--flight-min``, ``--first-min``, ``--long-min`` and ``--fps``
override the full run's 8 x 20 min, 20-min long flight and 2 fps (recorded under
``"settings"`` in the JSON).

Usage: ``python bench/align.py [--quick]``. Writes bench/results/align.json and align.png.
``--coreg-only --flights 16 --flight-min 20`` runs only the co-registration flights and
writes bench/results/align_coreg_16x20.json and .png.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import copy
import cProfile
import io
import math
import multiprocessing as mp
import os
import pstats
import resource
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "align"))

from _timing import Lane, LaneTiming, chunk_ratio, time_interleaved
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
AREA_R = (-60.0, -40.0, 60.0, 40.0)
METHODS = ("direct", "fast", "fast-no-flow", "ortho-sift")
GPS_SIGMA_M, GPS_TAU_S = 1.5, 120.0
RADIAL_MEDIAN = math.sqrt(2.0 * math.log(2.0))  # 1.177: per-axis std -> radial median

_WORLD: World | None = None


def world() -> World:
    """The shared simulated city."""
    global _WORLD
    if _WORLD is None:
        _WORLD = World(WorldParams(seed=WORLD_SEED))
    return _WORLD


def gps_floor_m(seconds: float) -> float:
    """The issue's floor: radial median of a map averaged over ``seconds`` of flight time.

    ``1.5 * sqrt(2 tau / T) * 1.18`` (valid for T >> tau), capped at one GPS draw.
    """
    if seconds <= 0:
        return GPS_SIGMA_M * RADIAL_MEDIAN
    return GPS_SIGMA_M * RADIAL_MEDIAN * min(1.0, math.sqrt(2.0 * GPS_TAU_S / seconds))


def gps_floor_exact_m(seconds: list[float]) -> float:
    """The same floor for independent flights of the given lengths, exactly.

    The variance of the mean of a stationary Gauss-Markov process over T seconds is
    ``v(T) = sigma^2 (2 tau / T) (1 - (tau / T)(1 - exp(-T / tau)))``. A flight's weight
    in the map is its share of the passes, i.e. of the time flown, so the map's variance
    is ``sum(T_i^2 v(T_i)) / (sum T_i)^2``.
    """
    if not seconds:
        return GPS_SIGMA_M * RADIAL_MEDIAN
    T = np.asarray(seconds, dtype=np.float64)
    r = GPS_TAU_S / T
    v = 2.0 * r * (1.0 - r * (1.0 - np.exp(-1.0 / r)))
    var = float(np.sum(T**2 * v) / np.sum(T) ** 2)
    return GPS_SIGMA_M * RADIAL_MEDIAN * math.sqrt(var)


def mean_gps_bias_m(fl: SimFlight) -> tuple[float, float]:
    """The flight's GPS error averaged over its frames (telemetry minus truth)."""
    e = np.array([[f.x_m - p.x_m, f.y_m - p.y_m] for f, p in zip(fl.fixes, fl.truth, strict=True)])
    return float(e[:, 0].mean()), float(e[:, 1].mean())


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (MiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@dataclass
class SimFlight:
    """A simulated flight: true poses, telemetry fixes per frame, and a frame renderer."""

    name: str
    intr: Intrinsics
    t: np.ndarray
    truth: list[Pose]
    fixes: list[TelemetryFix]
    seed: int

    def frames(self, n: int | None = None) -> Iterator[tuple[int, float, Any, TelemetryFix]]:
        """Render the first ``n`` frames in memory, in order (the renderer reuses its buffer)."""
        r = Renderer(world(), self.intr, RenderParams(seed=self.seed))
        for k, p in enumerate(self.truth[:n]):
            yield k, float(self.t[k]), r.render(p, t_s=float(self.t[k]), frame_idx=k), self.fixes[k]

    def no_images(self) -> Iterator[tuple[int, float, Any, TelemetryFix]]:
        """The frames without images (for DirectGeoRef, which never looks at them)."""
        for k in range(len(self.truth)):
            yield k, float(self.t[k]), None, self.fixes[k]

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


def accuracy(flight: SimFlight, out: list[Any]) -> dict[str, Any]:
    """Median / p90 ground error of an aligner's outputs against the truth, and ok share."""
    idx = [f.frame_idx for f in out]
    H = np.stack([f.H_img_to_world for f in out])
    err = frame_errors_m(flight.intr, H, [flight.truth[k] for k in idx])
    return {
        "err": err,
        "t": np.array([f.t for f in out]),
        "median_m": float(np.nanmedian(err)),
        "p90_m": float(np.nanpercentile(err, 90)),
        "ok_frac": float(np.mean([f.reason == "ok" for f in out])),
        "n": len(out),
    }


def run(
    aligner: Any,
    flight: SimFlight,
    frames: Iterator[tuple[int, float, Any, TelemetryFix]] | None = None,
    tick: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Push every frame, timing only ``push``/``close``; errors against the truth."""
    out = []
    busy = 0.0
    for k, t, img, fix in frames if frames is not None else flight.frames():
        c = time.perf_counter()
        out.append(aligner.push(k, t, img, fix))
        busy += time.perf_counter() - c
        if tick:
            tick(k)
    c = time.perf_counter()
    aligner.close()
    busy += time.perf_counter() - c
    return {
        **accuracy(flight, out),
        "fps": len(out) / busy,
        "ms_per_frame": 1000.0 * busy / len(out),
        "busy_s": busy,
    }


def _summary(r: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in r.items() if k not in ("err", "t")}


def load_avg() -> list[float]:
    """The 1, 5 and 15-minute load averages."""
    return [round(v, 2) for v in os.getloadavg()]


def interleaved(
    flight: SimFlight,
    aligners: dict[str, Any],
    frames: Iterator[tuple[int, float, Any, TelemetryFix]],
    chunk: int,
    every: dict[str, int] | None = None,
    limit: dict[str, int] | None = None,
) -> tuple[dict[str, dict[str, Any]], dict[str, LaneTiming]]:
    """Run several aligners side by side on one stream (:func:`time_interleaved`).

    Returns per method the accuracy and the per-chunk time summary, and the raw timings.
    """
    every = every or {}
    limit = limit or {}
    lanes = [Lane(m, a.push, every.get(m, 1), limit.get(m)) for m, a in aligners.items()]
    la0 = load_avg()
    res = time_interleaved(frames, lanes, chunk)
    for a in aligners.values():
        a.close()
    out = {}
    for m, lt in res.items():
        out[m] = {**accuracy(flight, lt.outputs), **lt.summary(), "load_avg": [la0, load_avg()]}
    return out, res


# ----- 1. speed-accuracy curves --------------------------------------------------------
def curves(quick: bool) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """All methods, three flights, frames rendered at several resolutions.

    The four methods run interleaved (chunks of 15 frames, the order rotating), so each
    frame is rendered once and all methods see the same machine load.
    """
    secs = 6.0 if quick else 12.0
    res = (0.125, 0.25) if quick else (0.125, 0.25, 0.5)
    rows = []
    ratios = []
    for r1080 in res:
        intr = paper_camera(r1080)
        fa1 = make_flight("A", AREA_A, secs, 5.0, 201, intr, START_T)
        fa2 = make_flight("A again", AREA_A, secs, 5.0, 202, intr, START_T + 86400.0)
        fb = make_flight("B", AREA_B, secs, 5.0, 203, intr, START_T + 2 * 86400.0)
        maps = {m: GlobalGroups() for m in METHODS if m.startswith("fast")}
        timings: dict[str, list[LaneTiming]] = {m: [] for m in METHODS}
        for fl in (fa1, fa2, fb):
            if fl is fb:
                maps = {m: GlobalGroups() for m in maps}
            aligners = {m: make_aligner(m, fl, 1.0, maps.get(m)) for m in METHODS}
            # A chunk is held while its lanes run; the renderer reuses its buffer.
            frames = ((k, t, img.copy(), fix) for k, t, img, fix in fl.frames())
            out, raw = interleaved(fl, aligners, frames, 15)
            for m in METHODS:
                timings[m].append(raw[m])
                rows.append(
                    {
                        "method": m,
                        "flight": fl.name,
                        "width_px": intr.width_px,
                        "scale_1080p": r1080,
                        **_summary(out[m]),
                    }
                )
        pooled = {m: _pool(timings[m]) for m in METHODS}
        sel = [r for r in rows if r["scale_1080p"] == r1080]
        ratios.append(
            {
                "scale_1080p": r1080,
                "fps": {m: 1000.0 / pooled[m].ms_per_frame() for m in METHODS},
                "median_m": {
                    m: float(np.median([r["median_m"] for r in sel if r["method"] == m]))
                    for m in METHODS
                },
                "fast_over_ortho": chunk_ratio(pooled["ortho-sift"], pooled["fast"]),
                "fast_over_no_flow": chunk_ratio(pooled["fast-no-flow"], pooled["fast"]),
                "no_flow_over_ortho": chunk_ratio(pooled["ortho-sift"], pooled["fast-no-flow"]),
            }
        )
    return rows, ratios


def _pool(ts: list[LaneTiming]) -> LaneTiming:
    """One lane's chunks over several flights, as one timing."""
    return LaneTiming(
        ts[0].name,
        np.concatenate([t.chunk_s_per_frame for t in ts]),
        float(sum(t.busy_s for t in ts)),
    )


# ----- 2. speed at 1080p on decoded frames ---------------------------------------------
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


# ----- 3. co-registration over flights (and the long flight) ---------------------------
def _per_minute(r: dict[str, Any], t0: float) -> list[float]:
    minute = ((r["t"] - t0) // 60.0).astype(int)
    return [float(np.nanmedian(r["err"][minute == m])) for m in range(int(minute.max()) + 1)]


def _quarters(err: np.ndarray) -> tuple[float, float]:
    q = max(len(err) // 4, 1)
    return float(np.nanmedian(err[:q])), float(np.nanmedian(err[-q:]))


def long_flight(quick: bool, minutes: float | None = None, fps: float = 2.0) -> dict[str, Any]:
    """One long flight from an empty map: per-minute error and the peak RSS minute by minute."""
    secs = 60.0 * minutes if minutes else (60.0 if quick else 1200.0)
    intr = paper_camera(0.25)
    fl = make_flight("L", AREA_R, secs, fps, 400, intr, START_T - 86400.0)
    d = run(make_aligner("direct", fl, 1.0), fl, fl.no_images())
    a = make_aligner("fast", fl, 1.0, GlobalGroups())
    mon: list[dict[str, float]] = []
    per_min = int(60 * fps)

    def tick(i: int) -> None:
        if (i + 1) % per_min == 0:
            mon.append(
                {
                    "minute": (i + 1) / per_min,
                    "peak_rss_mb": peak_rss_mb(),
                    "global_groups": float(len(a.groups)),
                    "stable_groups": float(len(a.stable)),
                }
            )
            print(f"[long] {mon[-1]}", flush=True)

    f = run(a, fl, tick=tick)
    fq, lq = _quarters(f["err"])
    dfq, dlq = _quarters(d["err"])
    return {
        "seconds": secs,
        "frame_rate_fps": fps,
        "render": f"{intr.width_px}x{intr.height_px}, processed at scale 1",
        "gps_mean_bias_m": list(mean_gps_bias_m(fl)),
        "fast_per_minute_median_m": _per_minute(f, fl.t[0]),
        "direct_per_minute_median_m": _per_minute(d, fl.t[0]),
        "fast_first_quarter_median_m": fq,
        "fast_last_quarter_median_m": lq,
        "direct_first_quarter_median_m": dfq,
        "direct_last_quarter_median_m": dlq,
        "fast_median_m": f["median_m"],
        "fast_p90_m": f["p90_m"],
        "fast_ms_per_frame": f["ms_per_frame"],
        "direct_median_m": d["median_m"],
        "monitor": mon,
        "peak_rss_mb": peak_rss_mb(),
    }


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
        "area_m": AREA_R,
        "realign_seconds": realign_s,
        "gps_sigma_m": GPS_SIGMA_M,
        "gps_tau_s": GPS_TAU_S,
        "per_flight": [],
        "realigned": [],
    }
    flights = []
    biases: list[tuple[float, float]] = []
    for k in range(n_flights):
        fl = make_flight(
            f"F{k + 1}", AREA_R, durations[k], fps, 401 + k, intr, START_T + k * 86400.0
        )
        flights.append(fl)
        d = run(make_aligner("direct", fl, 1.0), fl, fl.no_images())
        a = make_aligner("fast", fl, 1.0, groups)
        f = run(a, fl)
        est = math.degrees(a.compass.value_rad)
        yaw_err = [
            math.remainder(x.yaw_rad - p.yaw_rad, 2 * math.pi)
            for x, p in zip(fl.fixes, fl.truth, strict=True)
        ]
        true = -math.degrees(float(np.median(yaw_err)))
        biases.append(mean_gps_bias_m(fl))
        w = np.asarray(durations[: max(k, 1)])
        map_bias = np.average(np.asarray(biases[: max(k, 1)]), axis=0, weights=w)
        row = {
            "flight": k + 1,
            "earlier_flights": k,
            "seconds": durations[k],
            "map_seconds": sum(durations[:k]),
            "floor_m": gps_floor_m(sum(durations[:k])) if k else None,
            "floor_exact_m": gps_floor_exact_m(durations[:k]) if k else None,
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
        a = make_aligner("fast", fl, 1.0, copy.deepcopy(final))
        f = run(a, fl, fl.frames(n_re))
        res["realigned"].append(
            {"flight": fl.name, "median_m": f["median_m"], "p90_m": f["p90_m"], "n": f["n"]}
        )
    errs = [r["median_m"] for r in res["realigned"]]
    res["realigned_median_m"] = float(np.median(errs))
    res["realigned_floor_m"] = gps_floor_m(sum(durations))
    res["realigned_floor_exact_m"] = gps_floor_exact_m(durations)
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


def plot(doc: dict[str, Any], path: Path) -> None:
    """Six panels: curves, speed ratios, co-registration, long flight, RSS, profile."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 3, figsize=(17, 9.5))
    a = ax[0, 0]
    for m in METHODS:
        pts = [r for r in doc["curves"] if r["method"] == m and r["flight"] == "A again"]
        pts.sort(key=lambda r: r["scale_1080p"])
        a.plot([r["fps"] for r in pts], [r["median_m"] for r in pts], "o-", label=m)
        for r in pts:
            a.annotate(f"{r['width_px']}px", (r["fps"], r["median_m"]), fontsize=7)
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("frames/s (label: rendered width)")
    a.set_ylabel("median ground error (m)")
    a.set_title("speed-accuracy, flight 'A again' (ortho-sift: error-free orthoimage)")
    a.legend(fontsize=8)
    a = ax[0, 1]
    sr = doc["speed_1080p_ratios"]
    sc = [r["scale_1080p"] for r in sr]
    med = np.array([r["fast_over_ortho"]["median"] for r in sr])
    lo = np.array([r["fast_over_ortho"]["q25"] for r in sr])
    hi = np.array([r["fast_over_ortho"]["q75"] for r in sr])
    a.errorbar(
        sc,
        med,
        yerr=[med - lo, hi - med],
        fmt="o-",
        capsize=3,
        label="1080p decoded: fast / ortho-sift (per-chunk median, IQR)",
    )
    a.plot(
        sc,
        [r["fast_over_no_flow"]["median"] for r in sr],
        "s--",
        label="1080p decoded: fast / fast-no-flow",
    )
    cr = doc["curve_ratios"]
    a.plot(
        [r["scale_1080p"] for r in cr],
        [r["fast_over_ortho"]["median"] for r in cr],
        "^:",
        label="rendered: fast / ortho-sift",
    )
    a.axhline(10.0, color="grey", lw=0.8, ls=":")
    a.set_xscale("log", base=2)
    a.set_xlabel("processing resolution (scale of 1920x1080)")
    a.set_ylabel("speed ratio")
    a.set_title("speed ratio against resolution")
    a.legend(fontsize=8)
    co = doc["coregistration"]
    coreg_panel(ax[0, 2], co)
    a = ax[1, 0]
    lf = co["long_flight"]
    a.plot(lf["fast_per_minute_median_m"], "o-", label="fast")
    a.plot(lf["direct_per_minute_median_m"], "s--", label="direct")
    a.set_xlabel("minute of the long flight")
    a.set_ylabel("median ground error (m)")
    a.set_title(f"error over a {lf['seconds'] / 60:.0f}-minute flight")
    a.legend()
    a = ax[1, 1]
    mon = lf["monitor"]
    if mon:
        a.plot([m["minute"] for m in mon], [m["peak_rss_mb"] for m in mon], "o-", color="C3")
        a.set_ylabel("peak RSS (MiB)", color="C3")
        b = a.twinx()
        b.plot([m["minute"] for m in mon], [m["global_groups"] for m in mon], "s--", color="C0")
        b.set_ylabel("global groups", color="C0")
    a.set_xlabel("minute of the long flight")
    a.set_title("memory over the long flight")
    a = ax[1, 2]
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


def plot_coreg(co: dict[str, Any], path: Path) -> None:
    """Fast's median and p90 per flight against the map's mean GPS bias and its floor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, a = plt.subplots(figsize=(8, 4.8))
    coreg_panel(a, co)
    a.set_yscale("log")
    a.set_title(
        f"co-registration, {co['flights']} x {co['seconds_per_flight'] / 60:.0f} min "
        f"at {co['frame_rate_fps']:g} fps"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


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


def coreg_only(args: argparse.Namespace) -> None:
    """``--coreg-only``: the co-registration flights alone, to align_coreg_<K>x<M>.json/png."""
    c0 = time.perf_counter()
    co = coregistration(args.quick, args.flights, args.flight_min, args.first_min, args.fps)
    name = f"align_coreg_{co['flights']}x{co['seconds_per_flight'] / 60:g}"
    out = write_results(
        name, quick=args.quick, targets=coreg_targets(co), coregistration=co,
        wall_s=time.perf_counter() - c0, load_avg_end=list(os.getloadavg()),
    )  # fmt: skip
    plot_coreg(co, results_path(name, ".png"))
    Console().print(f"wrote {out} in {time.perf_counter() - c0:.0f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="A reduced run (under two minutes).")
    ap.add_argument("--flights", type=int, default=None, help="Co-registration flights (8).")
    ap.add_argument("--flight-min", type=float, default=None, help="Minutes per flight (20).")
    ap.add_argument("--first-min", type=float, default=None, help="Minutes of flight 1 (20).")
    ap.add_argument("--long-min", type=float, default=None, help="Long flight minutes (20).")
    ap.add_argument("--fps", type=float, default=2.0, help="Co-registration frame rate (2).")
    ap.add_argument(
        "--coreg-only",
        action="store_true",
        help="Only the co-registration flights (e.g. --flights 16 --flight-min 20), written "
        "to bench/results/align_coreg_<K>x<M>.json and .png.",
    )
    args = ap.parse_args()
    if args.coreg_only:
        coreg_only(args)
        return
    q = args.quick
    c0 = time.perf_counter()
    # The co-registration flights are the longest part: two more processes run them
    # beside the curves (2 cores). The 1080p timing runs first, alone: beside this
    # bench's own other sections the machine would be loaded three times over by the
    # bench itself. The workers start (idle) before it, so that their peak RSS, which
    # the long flight monitors, does not inherit this process's (OrthoimageSIFT's
    # orthoimage at scale 1 takes gigabytes).
    with cf.ProcessPoolExecutor(2, mp_context=mp.get_context("spawn")) as pool:
        for w in [pool.submit(time.sleep, 1.0) for _ in range(2)]:
            w.result()
        speed, speed_ratios, prof_text, timings = speed_1080p(q)
        fut = pool.submit(
            coregistration, q, args.flights, args.flight_min, args.first_min, args.fps
        )
        fut_long = pool.submit(long_flight, q, args.long_min, args.fps)
        cur, ratios = curves(q)
        co = fut.result()
        co["long_flight"] = fut_long.result()
    con = Console()
    t = Table(title="speed-accuracy (rendered at each resolution, processed at scale 1)")
    for col in ("method", "flight", "width", "median m", "p90 m", "fps", "ok"):
        t.add_column(col)
    for r in cur:
        t.add_row(
            r["method"],
            r["flight"],
            str(r["width_px"]),
            f"{r['median_m']:.2f}",
            f"{r['p90_m']:.2f}",
            f"{r['fps']:.1f}",
            f"{r['ok_frac']:.2f}",
        )
    con.print(t)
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
    t = Table(title="fast / ortho-sift speed ratio per chunk at 1080p (same scale)")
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
    t = Table(title="co-registration: flight k against the map of flights 1..k-1")
    cols = ("k", "direct med", "fast med", "fast p90", "floor", "exact", "|map bias|", "compass")
    for col in cols:
        t.add_column(col)
    for f in co["per_flight"]:
        t.add_row(
            str(f["flight"]),
            f"{f['direct_median_m']:.2f}",
            f"{f['fast_median_m']:.2f}",
            f"{f['fast_p90_m']:.2f}",
            "-" if f["floor_m"] is None else f"{f['floor_m']:.2f}",
            "-" if f["floor_exact_m"] is None else f"{f['floor_exact_m']:.2f}",
            f"{f['map_mean_bias_norm_m']:.2f}",
            f"{f['compass_bias_est_deg']:+.2f} / {f['compass_bias_true_deg']:+.2f}",
        )
    con.print(t)
    lf = co["long_flight"]
    con.print(
        f"long flight ({lf['seconds']:.0f} s) per-minute median, fast: "
        + ", ".join(f"{v:.2f}" for v in lf["fast_per_minute_median_m"])
        + "; direct: "
        + ", ".join(f"{v:.2f}" for v in lf["direct_per_minute_median_m"])
    )
    con.print(
        "re-aligned against the final map: "
        + ", ".join(f"{r['median_m']:.2f}" for r in co["realigned"])
        + f" (floor {co['realigned_floor_m']:.2f})"
    )

    sp = {(r["method"], r["scale_1080p"]): r for r in speed}
    mon = lf["monitor"]
    rss_growth = mon[-1]["peak_rss_mb"] - mon[min(4, len(mon) - 1)]["peak_rss_mb"] if mon else 0.0
    targets = [
        *coreg_targets(co),
        target(
            f"long flight ({lf['seconds'] / 60:.0f} min): last-quarter / first-quarter "
            "median error (fast)",
            lf["fast_last_quarter_median_m"] / lf["fast_first_quarter_median_m"],
            1.0,
            "ratio",
            "<=",
        ),
        target(
            "long flight: peak RSS growth after minute 5",
            rss_growth,
            64.0,
            "MiB",
            "<=",
        ),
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
                "(interleaved, median of per-chunk ratios)",
                r["fast_over_ortho"]["median"],
                10.0,
                "x",
                ">=",
            )
            for r in speed_ratios
        ],
    ]
    doc_extra = {
        "settings": {
            "flights": args.flights,
            "flight_min": args.flight_min,
            "first_min": args.first_min,
            "long_min": args.long_min,
            "fps": args.fps,
        },
        "notes": [
            "ortho-sift's orthoimage is rendered from the simulator's error-free basemap, "
            "so its error is matching error only; fast's error is bounded below by the "
            "averaged GPS bias (coregistration.per_flight[].floor_m), so the accuracies "
            "are never equal in simulation. The speed ratio is therefore quoted at equal "
            "processing resolution, at every scale (speed_1080p_ratios: median over "
            "30-frame chunks in which the methods ran in turn, rotating order, with the "
            "quartiles and the load average); ortho-sift is the more accurate at every "
            "scale.",
            "coregistration: frames rendered directly at 480x270 (= 1080p at scale 0.25) "
            "and aligned at 2 fps to keep 8 x 20 min affordable.",
        ],
        "curves": cur,
        "curve_ratios": ratios,
        "speed_1080p": speed,
        "speed_1080p_ratios": speed_ratios,
        "opencv_threads": cv2.getNumThreads(),
        "fast_timings_s": timings,
        "coregistration": co,
        "wall_s": time.perf_counter() - c0,
        "load_avg_end": list(__import__("os").getloadavg()),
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
