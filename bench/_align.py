"""The alignment benches' shared set-up: the simulated city, the flights, the error metric.

Simulated flights over the procedural city (world seed 1) with the simulator's default
GPS/compass/baro noise (GPS: Gauss-Markov bias 1.5 m per axis, 120 s, plus 0.3 m white
noise; compass: 2.5 degree bias plus 0.5 degree noise). The error of a pose is the
ground-position error (metres) of a 5 x 5 grid of image points projected with it against
the true pose (:func:`skyquery.align.ground_error_m`), per frame the grid mean, then
median and p90. The methods: ``direct`` (DirectGeoRef), ``fast`` (the paper's method),
``fast-no-flow`` and ``ortho-sift`` (OrthoimageSIFT against an orthoimage rendered from
the simulator's error-free basemap, so its error is matching error only).

One claim per script: ``align_curves.py`` (speed-accuracy curves), ``align_speed.py``
(speed at 1080p: at equal resolution, equal speed and equal accuracy),
``align_coreg.py`` (co-registration over flights), ``align_long.py`` (a long flight's
error and memory).
"""

from __future__ import annotations

import math
import os
import resource
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "align"))

from _timing import Lane, LaneTiming, time_interleaved
from _timing import chunk_ratio as chunk_ratio  # for the scripts
from rich.console import Console
from rich.table import Table

from _common import results_path, write_results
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
from skyquery.geo.camera import Camera, Intrinsics, Pose
from skyquery.sim import DroneParams, Renderer, RenderParams, Route, World, WorldParams
from skyquery.sim.drone import Trajectory, simulate_telemetry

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


def summary(r: dict[str, Any]) -> dict[str, Any]:
    """A run's result without its per-frame arrays (``err``, ``t``)."""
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


def pool_timings(ts: list[LaneTiming]) -> LaneTiming:
    """One lane's chunks over several flights, as one timing."""
    return LaneTiming(
        ts[0].name,
        np.concatenate([t.chunk_s_per_frame for t in ts]),
        float(sum(t.busy_s for t in ts)),
    )


def per_minute(r: dict[str, Any], t0: float) -> list[float]:
    """The median error of each minute of a run, from ``t0``."""
    minute = ((r["t"] - t0) // 60.0).astype(int)
    return [float(np.nanmedian(r["err"][minute == m])) for m in range(int(minute.max()) + 1)]


def quarters(err: np.ndarray) -> tuple[float, float]:
    """The median error of the first and of the last quarter of the frames."""
    q = max(len(err) // 4, 1)
    return float(np.nanmedian(err[:q])), float(np.nanmedian(err[-q:]))


def print_table(title: str, columns: Sequence[str], rows: Iterable[Sequence[str]]) -> None:
    """One table on the console (rich), a row of strings per entry."""
    t = Table(title=title)
    for col in columns:
        t.add_column(col)
    for row in rows:
        t.add_row(*row)
    Console().print(t)


def print_targets(targets: list[dict[str, Any]]) -> None:
    """The targets as a table on the console."""
    print_table(
        "targets",
        ("target", "value", "goal", "met"),
        ((g["name"], f"{g['value']:.3g}", f"{g['compare']} {g['goal']:g}", str(g["met"]))
         for g in targets),
    )  # fmt: skip


def save_figure(fig: Any, path: Path, dpi: int = 100) -> None:
    """Lay out, write and close a matplotlib figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def subplots(ncols: int, figsize: tuple[float, float]) -> tuple[Any, Any]:
    """A figure of ``ncols`` panels on the Agg backend (no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(1, ncols, figsize=figsize)


def speed_accuracy_panel(
    a: Any, rows: list[dict[str, Any]], label: Callable[[dict[str, Any]], str], xlabel: str,
    title: str,
) -> None:  # fmt: skip
    """Frames/s against median error of every method (log-log), one line per method over
    its settings (by scale), each point labelled ``label(row)``."""
    for m in METHODS:
        pts = sorted((r for r in rows if r["method"] == m), key=lambda r: r["scale_1080p"])
        a.plot([r["fps"] for r in pts], [r["median_m"] for r in pts], "o-", label=m)
        for r in pts:
            a.annotate(label(r), (r["fps"], r["median_m"]), fontsize=7)
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel(xlabel)
    a.set_ylabel("median ground error (m)")
    a.set_title(title)
    a.legend(fontsize=8)


def finish(
    name: str,
    quick: bool,
    targets: list[dict[str, Any]],
    doc: dict[str, Any],
    plot: Callable[[dict[str, Any], Path], None],
    started_s: float,
) -> Path:
    """Print the targets, write ``bench/results/<name>.json`` (with the command that ran,
    its time and the run's wall seconds) and its PNG (``plot(doc, path)``)."""
    print_targets(targets)
    out = write_results(name, quick=quick, targets=targets, **doc,
                        wall_s=time.perf_counter() - started_s)  # fmt: skip
    plot(doc, results_path(name, ".png"))
    Console().print(f"wrote {out} in {time.perf_counter() - started_s:.0f} s")
    return out
