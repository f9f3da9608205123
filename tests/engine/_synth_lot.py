"""A synthetic parking lot seen from a drone, generated column-wise, for the engine's
tests and ``bench/engine.py``.

The simulator (:mod:`skyquery.sim`) makes realistic flights, but a million detections from
it take minutes. This generator makes the same kind of data, detections and frame
footprints, in a second, with NumPy only, so that ``bench/engine.py`` can time the engine
alone on millions of detections, and the tests can check batched tracking and incremental
execution on thousands. It is test and benchmark code, not part of the package: the bench
imports it from here (it puts ``tests/engine`` on its path).

The world: a lot of ``pairs`` double rows of spots. A spot is ``spot_w_m`` wide (x) and
``spot_d_m`` deep (y); the two rows of a pair face each other, and pairs are separated by
``aisle_m`` aisles. Cars park facing north (1.9 m x 4.5 m boxes). In each flight a spot
is occupied with probability ``occupancy``; an occupied spot keeps the same car as in the
previous flight with probability ``stay``; a car parks for the whole flight, or (with
probability ``turnover``) arrives or leaves at a uniform time during it. Cars also drive
east or west along the aisles at ``speed_mps`` (``movers`` at any time).

The drone flies a lawn-mower path at ``drone_mps`` over the lot, back and forth for the
whole flight, with an axis-aligned ``footprint_m`` footprint. A car is detected in a frame
when its centre is in the footprint, with Gaussian centre jitter ``jitter_m`` and misses at
``miss_rate``. Flights are ``gap_s`` apart.

Examples
--------
>>> lot = SynthParams(minutes=0.5, n_flights=2, pairs=2, columns=10)
>>> d, f = synth_parking(lot)
>>> sorted(set(d.flight_id.tolist())), len(f)
(['synth-00', 'synth-01'], 300)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from skyquery.engine.dataframes import Detections, Footprints
from skyquery.engine.ops.detection import GROUNDTRUTH, detection_ids
from skyquery.errors import ParamError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: A parked car's box across (x) and along (y), metres.
CAR_W_M, CAR_L_M = 1.9, 4.5


@dataclass(frozen=True)
class SynthParams:
    """The lot, the cars, the drone and the noise (see the module docstring)."""

    n_flights: int = 8
    minutes: float = 20.0
    fps: float = 5.0
    gap_s: float = 3600.0
    start_t: float = 1715695200.0
    pairs: int = 12
    columns: int = 133
    spot_w_m: float = 2.7
    spot_d_m: float = 5.5
    aisle_m: float = 7.0
    occupancy: float = 0.6
    stay: float = 0.7
    turnover: float = 0.2
    movers: int = 10
    speed_mps: float = 5.0
    footprint_m: tuple[float, float] = (80.0, 45.0)
    drone_mps: float = 4.0
    jitter_m: float = 0.1
    miss_rate: float = 0.02
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("n_flights", "pairs", "columns"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ParamError(f"{name} must be an integer >= 1, got {v!r}")
        if not isinstance(self.movers, int) or self.movers < 0:
            raise ParamError(f"movers must be an integer >= 0, got {self.movers!r}")
        for name in ("minutes", "fps", "spot_w_m", "spot_d_m", "aisle_m", "speed_mps",
                     "drone_mps"):  # fmt: skip
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ParamError(f"{name} must be a finite number > 0, got {v!r}")
        for name in ("occupancy", "stay", "turnover"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ParamError(f"{name} must be in [0, 1], got {v!r}")
        if not 0.0 <= self.miss_rate < 1.0:
            raise ParamError(f"miss_rate must be in [0, 1), got {self.miss_rate!r}")
        if not (math.isfinite(self.jitter_m) and self.jitter_m >= 0):
            raise ParamError(f"jitter_m must be a finite number >= 0, got {self.jitter_m!r}")
        if not (self.gap_s >= self.minutes * 60.0):
            raise ParamError(f"gap_s must be at least the flight length, got {self.gap_s!r}")
        fw, fh = self.footprint_m
        if not (fw > 0 and fh > 0):
            raise ParamError(f"footprint_m must be two sizes > 0, got {self.footprint_m!r}")

    @property
    def pair_m(self) -> float:
        """The y extent of one double row and its aisle."""
        return 2 * self.spot_d_m + self.aisle_m

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        """The lot's extent."""
        return (0.0, 0.0, self.columns * self.spot_w_m, self.pairs * self.pair_m)

    def flight_id(self, k: int) -> str:
        """The id of flight ``k``."""
        return f"synth-{k:02d}"


def spot_centres(p: SynthParams) -> tuple[FloatArray, FloatArray]:
    """The centre of every spot, row by row (``2 * pairs`` rows of ``columns``)."""
    row_y = (np.arange(p.pairs)[:, None] * p.pair_m + np.array([0.5, 1.5]) * p.spot_d_m).ravel()
    col_x = (np.arange(p.columns) + 0.5) * p.spot_w_m
    yy, xx = np.meshgrid(row_y, col_x, indexing="ij")
    return xx.ravel(), yy.ravel()


def _drone_path(p: SynthParams, t_rel: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Footprint centre at flight-relative times: a lawn-mower path, there and back."""
    xmin, ymin, xmax, ymax = p.bounds_m
    fw, fh = p.footprint_m
    lines = max(1, math.ceil((ymax - ymin) / fh))
    ys = ymin + fh / 2 + np.arange(lines) * fh
    x0, x1 = xmin + fw / 2, max(xmin + fw / 2, xmax - fw / 2)
    pts = []
    for k, y in enumerate(ys):
        a, b = (x0, x1) if k % 2 == 0 else (x1, x0)
        pts += [(a, y), (b, y)]
    way = np.asarray(pts + pts[::-1][1:])  # there and back: a closed loop
    seg = np.hypot(*np.diff(way, axis=0).T)
    s = np.append(0.0, np.cumsum(seg))
    dist = np.mod(t_rel * p.drone_mps, s[-1]) if s[-1] > 0 else np.zeros_like(t_rel)
    return np.interp(dist, s, way[:, 0]), np.interp(dist, s, way[:, 1])


def synth_parking(p: SynthParams) -> tuple[Detections, Footprints]:
    """Detections (model ``'groundtruth'``) and footprints of every flight of ``p``.

    ``extra['object_id']`` of a detection is the true car (-1 never occurs: no false
    positives), so the tracker's output can be scored.
    """
    rng = np.random.default_rng(p.seed)
    sx, sy = spot_centres(p)
    n_spots = len(sx)
    n_frames = round(p.minutes * 60.0 * p.fps)
    dur = n_frames / p.fps
    fw, fh = p.footprint_m
    # Columns flight by flight, joined once at the end (no per-flight Detections to copy).
    parts: dict[str, list[npt.NDArray[np.generic]]] = {
        k: [] for k in ("id", "frame_idx", "t", "xmin_m", "ymin_m", "xmax_m", "ymax_m", "obj")
    }
    counts: list[int] = []
    foots: list[Footprints] = []
    car = np.full(n_spots, -1, np.int64)
    next_car = 0
    for k in range(p.n_flights):
        fid = p.flight_id(k)
        t0 = p.start_t + k * p.gap_s
        t_rel = np.arange(n_frames) / p.fps
        cx, cy = _drone_path(p, t_rel)
        fx0, fy0, fx1, fy1 = cx - fw / 2, cy - fh / 2, cx + fw / 2, cy + fh / 2
        corners = np.stack([np.column_stack(c) for c in
                            ((fx0, fy0), (fx1, fy0), (fx1, fy1), (fx0, fy1))], axis=1)  # fmt: skip
        foots.append(Footprints.from_corners(fid, np.arange(n_frames), t0 + t_rel, corners))
        # Who parks where in this flight.
        occupied = rng.random(n_spots) < p.occupancy
        same = (car >= 0) & occupied & (rng.random(n_spots) < p.stay)
        fresh = occupied & ~same
        car = np.where(same, car, -1)
        car[fresh] = next_car + np.arange(int(fresh.sum()))
        next_car += int(fresh.sum())
        arrive = np.zeros(n_spots)
        leave = np.full(n_spots, dur)
        moves = occupied & (rng.random(n_spots) < p.turnover)
        cut = rng.random(n_spots) * dur
        arrives = moves & (rng.random(n_spots) < 0.5)
        arrive[arrives] = cut[arrives]
        leave[moves & ~arrives] = cut[moves & ~arrives]
        # Spots in each frame's footprint: the lattice makes this arithmetic.
        c0 = np.clip(np.ceil(fx0 / p.spot_w_m - 0.5), 0, p.columns).astype(np.int64)
        c1 = np.clip(np.floor(fx1 / p.spot_w_m - 0.5), -1, p.columns - 1).astype(np.int64)
        row_y = sy[:: p.columns]
        r0 = np.searchsorted(row_y, fy0, "left")
        r1 = np.searchsorted(row_y, fy1, "right") - 1
        nc, nr = np.maximum(c1 - c0 + 1, 0), np.maximum(r1 - r0 + 1, 0)
        cnt = nc * nr
        fr = np.repeat(np.arange(n_frames), cnt)
        q = np.arange(len(fr)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        spot = (r0[fr] + q // nc[fr]) * p.columns + c0[fr] + q % nc[fr]
        tr = t_rel[fr]
        seen = (car[spot] >= 0) & (arrive[spot] <= tr) & (tr < leave[spot])
        fr, spot = fr[seen], spot[seen]
        x, y, obj = sx[spot], sy[spot], car[spot]
        w, ln = np.full(len(fr), CAR_W_M), np.full(len(fr), CAR_L_M)
        # Moving cars along the aisles, east or west, entering evenly through the flight.
        if p.movers:
            xmax = p.bounds_m[2]
            cross_s = xmax / p.speed_mps
            n_mov = max(1, round(p.movers * dur / cross_s))
            enter = np.sort(rng.random(n_mov)) * dur
            aisle = rng.integers(0, p.pairs, n_mov)
            east = rng.random(n_mov) < 0.5
            mf = np.repeat(np.arange(n_frames)[None, :], n_mov, 0).ravel()
            mi = np.repeat(np.arange(n_mov), n_frames)
            ds = (t_rel[mf] - enter[mi]) * p.speed_mps
            mx = np.where(east[mi], ds, xmax - ds)
            my = aisle[mi] * p.pair_m + 2 * p.spot_d_m + p.aisle_m / 2
            inside = (ds >= 0) & (ds <= xmax) & (mx >= fx0[mf]) & (mx <= fx1[mf])
            inside &= (my >= fy0[mf]) & (my <= fy1[mf])
            mf, mi, mx, my = mf[inside], mi[inside], mx[inside], my[inside]
            fr = np.concatenate([fr, mf])
            x, y = np.concatenate([x, mx]), np.concatenate([y, my])
            obj = np.concatenate([obj, 10_000_000 + k * 100_000 + mi])
            w = np.concatenate([w, np.full(len(mf), CAR_L_M)])
            ln = np.concatenate([ln, np.full(len(mf), CAR_W_M)])
        keep = rng.random(len(fr)) >= p.miss_rate
        jit = rng.normal(0.0, p.jitter_m, (2, len(fr))) if p.jitter_m > 0 else np.zeros((2, 1))
        x, y = x + jit[0], y + jit[1]
        order = np.lexsort((x, fr))
        order = order[keep[order]]
        fr, x, y, obj, w, ln = fr[order], x[order], y[order], obj[order], w[order], ln[order]
        cols = {"id": detection_ids(fid, len(fr)), "frame_idx": fr, "t": t0 + t_rel[fr],
                "xmin_m": x - w / 2, "ymin_m": y - ln / 2, "xmax_m": x + w / 2,
                "ymax_m": y + ln / 2, "obj": obj}  # fmt: skip
        for key, col in cols.items():
            parts[key].append(col)
        counts.append(len(fr))
    names = np.asarray([p.flight_id(k) for k in range(p.n_flights)], dtype=object)
    joined = {}
    for key in list(parts):
        joined[key] = np.concatenate(parts.pop(key))  # each part freed once joined
    dets = Detections.from_columns(
        flight_id=np.repeat(names, counts),
        model=GROUNDTRUTH,
        extra={"object_id": joined.pop("obj")},
        **joined,
    )
    return dets, Footprints.concat(foots)
