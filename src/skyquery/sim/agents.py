"""Agents over time: parked cars, moving cars, pedestrians, jaywalkers and cycle-lane stops.

Every agent's whole life is drawn up front from the seed, as a table of intervals and
straight-line motions, so that the state at any instant is a vectorised lookup
(:meth:`Agents.states`) and the world-level ground truth (parked intervals, jaywalking
events, cycle-lane stops) is exact.

Sizes and speeds come from published figures:

* Cars are 4.2-4.9 m x 1.75-1.9 m x 1.45-1.6 m (a mid-size sedan is about 4.5 x 1.8 m).
* Urban traffic moves at 30-50 km/h (8-14 m/s), the usual city speed limits.
* Pedestrians occupy about 0.5 m (shoulder breadth, Fruin 1971) and walk at 1.2-1.5 m/s
  (Knoblauch et al. 1996: mean 1.35 m/s for younger adults at crossings).
* Parking lots fill by time of day per kind (:data:`OCCUPANCY_PROFILES`): residential lots
  are full at night and half empty by day, office lots full in working hours, retail lots
  peak in the afternoon with short stays; a retail lot can have a "sale" that lifts its
  demand for a few hours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from shapely.geometry import Polygon

from skyquery.arrays import FloatArray, IntArray
from skyquery.errors import ParamError
from skyquery.flight.groundtruth import CycleLaneStops, ParkedIntervals
from skyquery.sim.layout import CityPlan, Road
from skyquery.sim.objects import CLASS_ID, ObjectStates

#: Target occupancy per hour of local day (0..23) for each lot kind, and kerbside spots.
OCCUPANCY_PROFILES: dict[str, tuple[float, ...]] = {
    "residential": (0.9,) * 7
    + (0.8, 0.6, 0.5, 0.45, 0.45, 0.45, 0.45, 0.45, 0.5, 0.6)
    + (0.75, 0.85, 0.9, 0.9, 0.9, 0.9, 0.9),
    "office": (0.05,) * 7
    + (0.3, 0.75, 0.9, 0.92, 0.92, 0.85, 0.9, 0.9, 0.85, 0.6)
    + (0.3, 0.15, 0.1, 0.05, 0.05, 0.05, 0.05),
    "retail": (0.05,) * 8
    + (0.15, 0.3, 0.45, 0.6, 0.7, 0.65, 0.65, 0.7, 0.75)
    + (0.75, 0.65, 0.45, 0.25, 0.1, 0.05, 0.05),
    "kerb": (0.7,) * 7 + (0.6,) * 10 + (0.7,) * 7,
}
#: Mean stay per kind in hours (long for homes and offices, short for shops and streets).
MEAN_STAY_H: dict[str, float] = {"residential": 6.0, "office": 4.0, "retail": 0.75, "kerb": 1.5}


@dataclass(frozen=True)
class AgentsParams:
    """How many agents of each kind, and how they behave.

    Parameters
    ----------
    seed : int
        Seeds every draw.
    n_moving_cars : int
        Cars driving along the streets at any time.
    n_pedestrians : int
        Pedestrians walking along sidewalks at any time.
    crossings_per_h : float
        Road crossings per hour in the whole world; ``jaywalk_fraction`` of them are
        outside a crosswalk.
    jaywalk_fraction : float
        Share of crossings made outside crosswalks.
    cycle_stops_per_h : float
        Cars stopping in a cycle lane per hour (deliveries, pick-ups), each for 1-10 min.
    sale_probability : float
        Chance that a retail lot has a sale (double demand for 3 h) in the window.
    utc_offset_h : float
        Local time minus UTC, for the time-of-day profiles (-5 for Ohio in winter).
    """

    seed: int = 0
    n_moving_cars: int = 30
    n_pedestrians: int = 60
    crossings_per_h: float = 240.0
    jaywalk_fraction: float = 0.25
    cycle_stops_per_h: float = 12.0
    sale_probability: float = 0.3
    utc_offset_h: float = -5.0

    def __post_init__(self) -> None:
        for name in ("n_moving_cars", "n_pedestrians"):
            v = getattr(self, name)
            if int(v) != v or not (0 <= v <= 10_000):
                raise ParamError(f"agents {name} must be an integer in [0, 10000], got {v!r}")
        for name in ("crossings_per_h", "cycle_stops_per_h"):
            v = float(getattr(self, name))
            if not (0.0 <= v <= 100_000.0):
                raise ParamError(f"agents {name} must be in [0, 100000], got {v!r}")
        for name in ("jaywalk_fraction", "sale_probability"):
            v = float(getattr(self, name))
            if not (0.0 <= v <= 1.0):
                raise ParamError(f"agents {name} must be in [0, 1], got {v!r}")
        if not (-14.0 <= self.utc_offset_h <= 14.0):
            raise ParamError(f"agents utc_offset_h must be in [-14, 14], got {self.utc_offset_h!r}")


@dataclass(frozen=True)
class Crossings:
    """Pedestrians crossing a carriageway on a straight line at constant speed."""

    object_id: IntArray
    road_id: IntArray
    jaywalk: npt.NDArray[np.bool_]
    x0_m: FloatArray
    y0_m: FloatArray
    x1_m: FloatArray
    y1_m: FloatArray
    t_start: FloatArray
    t_end: FloatArray


def _car_sizes(rng: np.random.Generator, n: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    return rng.uniform(4.2, 4.9, n), rng.uniform(1.75, 1.9, n), rng.uniform(1.45, 1.6, n)


def _car_colours(rng: np.random.Generator, n: int) -> npt.NDArray[np.uint8]:
    # The world's car colours by share: white, black, grey, silver, blue, red, other.
    palette = np.array(
        [
            [235, 235, 232],
            [25, 25, 28],
            [110, 112, 115],
            [185, 188, 190],
            [30, 60, 140],
            [160, 25, 30],
            [90, 70, 40],
        ],
        dtype=np.uint8,
    )
    share = np.array([0.35, 0.19, 0.15, 0.1, 0.08, 0.08, 0.05])
    return palette[rng.choice(len(palette), size=n, p=share / share.sum())]


class Agents:
    """All agents of a world over ``[start_t, start_t + duration_s]``.

    Parameters
    ----------
    plan : CityPlan
        The world's vector layers.
    params : AgentsParams
        Counts and behaviours.
    start_t, duration_s : float
        The simulated window (Unix seconds, seconds).
    """

    def __init__(
        self, plan: CityPlan, params: AgentsParams, start_t: float, duration_s: float
    ) -> None:
        if not duration_s > 0:
            raise ParamError(f"agents duration_s must be > 0, got {duration_s!r}")
        self.plan, self.params = plan, params
        self.start_t, self.end_t = float(start_t), float(start_t) + float(duration_s)
        rng = np.random.default_rng([params.seed, 202])
        self._next_id = 0
        self._parked(rng)
        self._movers(rng)
        self._walkers(rng)
        self._crossings(rng)
        self._cycle_stops(rng)

    def _ids(self, n: int) -> IntArray:
        ids = np.arange(self._next_id, self._next_id + n, dtype=np.int64)
        self._next_id += n
        return ids

    # ----- parked cars --------------------------------------------------------------------
    def _parked(self, rng: np.random.Generator) -> None:
        pl = self.plan
        n_spots = len(pl.spots)
        kinds = [pl.lot_kind[lot] if lot >= 0 else "kerb" for lot in pl.spot_lot]
        sale_start = {
            lot: self.start_t + rng.uniform(0, max(self.end_t - self.start_t - 3 * 3600, 1.0))
            for lot, k in enumerate(pl.lot_kind)
            if k == "retail" and rng.uniform() < self.params.sale_probability
        }
        self.sales = sale_start
        spot_ids, t0s, t1s = [], [], []
        off = self.params.utc_offset_h * 3600.0
        for s in range(n_spots):
            kind = kinds[s]
            prof = OCCUPANCY_PROFILES[kind]
            stay_s = MEAN_STAY_H[kind] * 3600.0
            lot = pl.spot_lot[s]

            def occ(t: float, prof: tuple[float, ...] = prof, lot: int = lot) -> float:
                p = prof[int(((t + off) % 86400.0) // 3600.0)]
                s0 = self.sales.get(lot)
                if s0 is not None and s0 <= t < s0 + 3 * 3600.0:
                    p = min(0.97, 2.0 * p)
                return p

            t = self.start_t
            occupied = rng.uniform() < occ(t)
            # An arrival rate that makes the long-run occupancy p: p / ((1 - p) * stay).
            while t < self.end_t:
                if occupied:
                    dur = rng.exponential(stay_s)
                    spot_ids.append(s)
                    t0s.append(t)
                    t1s.append(min(t + dur, self.end_t))
                    t += dur
                    occupied = False
                else:
                    p = occ(t)
                    rate = p / max(1.0 - p, 0.03) / stay_s
                    # Re-evaluate the rate at least every 15 min (piecewise-constant hours).
                    wait = rng.exponential(1.0 / rate) if rate > 0 else math.inf
                    if wait > 900.0:
                        t += 900.0
                        continue
                    t += wait
                    occupied = True
        n = len(spot_ids)
        self.parked = ParkedIntervals(
            self._ids(n), np.asarray(spot_ids, dtype=np.int64), np.asarray(t0s), np.asarray(t1s)
        )
        self._parked_size = _car_sizes(rng, n)
        self._parked_rgb = _car_colours(rng, n)
        sp = np.asarray([g.centroid.coords[0] for g in pl.spots]).reshape(-1, 2)
        self._spot_xy = sp
        self._spot_heading = np.asarray(pl.spot_heading_rad, dtype=np.float64).reshape(-1)
        # A parked car is never perfectly centred or aligned, but it stays inside its stall:
        # a kerbside stall leaves a car 0.25-0.33 m each side, which an unclipped 0.15 m
        # draw often exceeds, and a car that far out stands in the cycle lane beside it, a
        # hazard that the ground truth would not list.
        jitter = rng.normal(0.0, [0.15, 0.1, 0.03], size=(n, 3))
        sid = self.parked.spot_id
        ext = _stall_extents(pl.spots, self._spot_heading)
        self._parked_jitter = _inside_stall(
            jitter, self._spot_heading[sid], ext[sid], self._parked_size[0], self._parked_size[1]
        )

    # ----- moving cars --------------------------------------------------------------------
    def _movers(self, rng: np.random.Generator) -> None:
        pl = self.plan
        roads = pl.roads
        # Without streets (an orthophoto world) nobody drives or walks along them.
        n = self.params.n_moving_cars if roads else 0
        x0, y0, x1, y1 = pl.bounds_m
        self._mv_id = self._ids(n)
        r_draw = rng.integers(len(roads), size=n) if roads else np.zeros(n, dtype=np.int64)
        d_draw = rng.choice([-1.0, 1.0], size=n)
        u_draw = rng.uniform(0, 1, n)
        # Every lane of every street carries traffic: the cars are dealt out to the lanes in
        # turn (a lane gets n // lanes or one more), in an order set by the draws above. A
        # free draw per car leaves many lanes without a car for the whole window (11 of 28
        # in the city of seed 7 with 30 cars), and a program that learns the roads from
        # car tracks never sees those lanes.
        slots = [
            (ri, dr, ln)
            for ri, r in enumerate(roads)
            for dr in (1.0, -1.0)
            for ln in range(r.lanes_per_dir)
        ]
        rank = np.empty(n, dtype=np.int64)
        rank[np.lexsort((u_draw, d_draw, r_draw))] = np.arange(n)
        slot = np.asarray(slots, dtype=np.float64).reshape(-1, 3)[rank % max(len(slots), 1)]
        r_idx = slot[:, 0].astype(np.int64) if n else np.zeros(0, dtype=np.int64)
        self._mv_dir = slot[:, 1] if n else np.zeros(0)
        lane = slot[:, 2] if n else np.zeros(0)
        # Drive on the right: the lane centre is to the right of the centre line.
        self._mv_off = -self._mv_dir * (lane + 0.5) * 3.5
        self._mv_ns = np.array([roads[i].axis == "ns" for i in r_idx], dtype=bool)
        self._mv_c = np.array([roads[i].center_m for i in r_idx], dtype=np.float64)
        self._mv_lo = np.where(self._mv_ns, y0, x0)
        self._mv_len = np.where(self._mv_ns, y1 - y0, x1 - x0)
        self._mv_s0 = rng.uniform(0, 1, n) * self._mv_len
        self._mv_v = rng.uniform(8.0, 14.0, n)
        self._mv_size = _car_sizes(rng, n)
        self._mv_rgb = _car_colours(rng, n)

    # ----- pedestrians on sidewalks ------------------------------------------------------
    def _walkers(self, rng: np.random.Generator) -> None:
        pl = self.plan
        roads = pl.roads
        n = self.params.n_pedestrians if roads else 0
        x0, y0, x1, y1 = pl.bounds_m
        self._pd_id = self._ids(n)
        r_idx = rng.integers(len(roads), size=n) if roads else np.zeros(n, dtype=np.int64)
        side = rng.choice([-1.0, 1.0], size=n)
        half_c = np.array([roads[i].half_carriageway_m for i in r_idx], dtype=np.float64)
        self._pd_off = side * (half_c + rng.uniform(0.8, 2.4, n))
        self._pd_dir = rng.choice([-1.0, 1.0], size=n)
        self._pd_ns = np.array([roads[i].axis == "ns" for i in r_idx], dtype=bool)
        self._pd_c = np.array([roads[i].center_m for i in r_idx], dtype=np.float64)
        self._pd_lo = np.where(self._pd_ns, y0, x0)
        self._pd_len = np.where(self._pd_ns, y1 - y0, x1 - x0)
        self._pd_s0 = rng.uniform(0, 1, n) * self._pd_len
        self._pd_v = rng.uniform(1.2, 1.5, n)
        self._pd_rgb = rng.integers(40, 230, size=(n, 3)).astype(np.uint8)

    # ----- crossings (on crosswalks and jaywalking) ----------------------------------------
    def _crossings(self, rng: np.random.Generator) -> None:
        pl = self.plan
        dur = self.end_t - self.start_t
        n = int(rng.poisson(self.params.crossings_per_h * dur / 3600.0)) if pl.roads else 0
        jay = rng.uniform(size=n) < self.params.jaywalk_fraction
        road_id = np.empty(n, dtype=np.int64)
        xa, ya, xb, yb = (np.empty(n) for _ in range(4))
        t0 = self.start_t + rng.uniform(0, dur, n)
        v = rng.uniform(1.2, 1.5, n)
        x_lo, y_lo, x_hi, y_hi = pl.bounds_m
        cw_road = np.asarray(pl.crosswalk_road, dtype=np.int64)
        for k in range(n):
            if jay[k] or not len(pl.crosswalks):
                r: Road = pl.roads[int(rng.integers(len(pl.roads)))]
                lo, hi = (y_lo, y_hi) if r.axis == "ns" else (x_lo, x_hi)
                # Anywhere along the road at least 15 m from a junction's crosswalks.
                for _ in range(50):
                    s = float(rng.uniform(lo + 5, hi - 5))
                    if not self._near_junction(r, s, 15.0):
                        break
                a_s, across = s, (r.half_carriageway_m + 0.5)
                jay[k] = True
            else:
                c = int(rng.integers(len(pl.crosswalks)))
                r = pl.roads[int(cw_road[c])]
                cx, cy = pl.crosswalks[c].centroid.coords[0]
                a_s = cy if r.axis == "ns" else cx
                across = r.half_carriageway_m + 0.5
            sgn = 1.0 if rng.uniform() < 0.5 else -1.0
            road_id[k] = r.id
            if r.axis == "ns":
                xa[k], ya[k] = r.center_m - sgn * across, a_s
                xb[k], yb[k] = r.center_m + sgn * across, a_s
            else:
                xa[k], ya[k] = a_s, r.center_m - sgn * across
                xb[k], yb[k] = a_s, r.center_m + sgn * across
        t1 = t0 + np.hypot(xb - xa, yb - ya) / v
        self.crossings = Crossings(self._ids(n), road_id, jay, xa, ya, xb, yb, t0, t1)
        self._cr_rgb = rng.integers(40, 230, size=(n, 3)).astype(np.uint8)

    def _near_junction(self, r: Road, s: float, margin_m: float) -> bool:
        for o in self.plan.roads:
            if o.axis != r.axis and abs(o.center_m - s) < o.half_carriageway_m + margin_m:
                return True
        return False

    # ----- cars stopped in cycle lanes ----------------------------------------------------
    def _cycle_stops(self, rng: np.random.Generator) -> None:
        pl = self.plan
        dur = self.end_t - self.start_t
        lanes = pl.cycle_lanes
        n = int(rng.poisson(self.params.cycle_stops_per_h * dur / 3600.0)) if lanes else 0
        lane = rng.integers(len(lanes), size=n) if n else np.zeros(0, dtype=np.int64)
        x, y, hd = np.empty(n), np.empty(n), np.empty(n)
        for k in range(n):
            g = lanes[int(lane[k])]
            bx0, by0, bx1, by1 = g.bounds
            ns = (by1 - by0) > (bx1 - bx0)
            if ns:
                x[k] = (bx0 + bx1) / 2
                y[k] = rng.uniform(by0 + 3, max(by1 - 3, by0 + 3.01))
                hd[k] = math.pi / 2 if rng.uniform() < 0.5 else -math.pi / 2
            else:
                y[k] = (by0 + by1) / 2
                x[k] = rng.uniform(bx0 + 3, max(bx1 - 3, bx0 + 3.01))
                hd[k] = 0.0 if rng.uniform() < 0.5 else math.pi
        t0 = self.start_t + rng.uniform(0, dur, n)
        t1 = np.minimum(t0 + rng.uniform(60.0, 600.0, n), self.end_t)
        self.cycle_stops = CycleLaneStops(self._ids(n), lane.astype(np.int64), x, y, hd, t0, t1)
        self._cs_size = _car_sizes(rng, n)
        self._cs_rgb = _car_colours(rng, n)

    # ----- state at an instant --------------------------------------------------------------
    def states(self, t: float) -> ObjectStates:
        """Every object on the ground at Unix time ``t``."""
        car, ped = CLASS_ID["car"], CLASS_ID["pedestrian"]
        parts: list[ObjectStates] = []
        pk = self.parked
        m = (pk.t_start <= t) & (t < pk.t_end)
        if m.any():
            sid = pk.spot_id[m]
            j = self._parked_jitter[m]
            h = self._spot_heading[sid] + j[:, 2]
            L, W, Hh = (a[m] for a in self._parked_size)
            parts.append(
                ObjectStates(
                    pk.object_id[m],
                    np.full(int(m.sum()), car, dtype=np.int64),
                    self._spot_xy[sid, 0] + j[:, 0],
                    self._spot_xy[sid, 1] + j[:, 1],
                    h,
                    L,
                    W,
                    Hh,
                    self._parked_rgb[m],
                )
            )
        if len(self._mv_id):
            s = np.mod(self._mv_s0 + self._mv_dir * self._mv_v * (t - self.start_t), self._mv_len)
            a = self._mv_lo + s
            x = np.where(self._mv_ns, self._mv_c + self._mv_off, a)
            y = np.where(self._mv_ns, a, self._mv_c + self._mv_off)
            h = np.where(
                self._mv_ns,
                np.where(self._mv_dir > 0, math.pi / 2, -math.pi / 2),
                np.where(self._mv_dir > 0, 0.0, math.pi),
            )
            L, W, Hh = self._mv_size
            parts.append(
                ObjectStates(
                    self._mv_id,
                    np.full(len(x), car, dtype=np.int64),
                    x,
                    y,
                    h,
                    L,
                    W,
                    Hh,
                    self._mv_rgb,
                )
            )
        if len(self._pd_id):
            s = np.mod(self._pd_s0 + self._pd_dir * self._pd_v * (t - self.start_t), self._pd_len)
            a = self._pd_lo + s
            x = np.where(self._pd_ns, self._pd_c + self._pd_off, a)
            y = np.where(self._pd_ns, a, self._pd_c + self._pd_off)
            h = np.where(
                self._pd_ns,
                np.where(self._pd_dir > 0, math.pi / 2, -math.pi / 2),
                np.where(self._pd_dir > 0, 0.0, math.pi),
            )
            parts.append(_peds(self._pd_id, x, y, h, self._pd_rgb, ped))
        cr = self.crossings
        m = (cr.t_start <= t) & (t < cr.t_end)
        if m.any():
            f = (t - cr.t_start[m]) / (cr.t_end[m] - cr.t_start[m])
            x = cr.x0_m[m] + f * (cr.x1_m[m] - cr.x0_m[m])
            y = cr.y0_m[m] + f * (cr.y1_m[m] - cr.y0_m[m])
            h = np.arctan2(cr.y1_m[m] - cr.y0_m[m], cr.x1_m[m] - cr.x0_m[m])
            parts.append(_peds(cr.object_id[m], x, y, h, self._cr_rgb[m], ped))
        cs = self.cycle_stops
        m = (cs.t_start <= t) & (t < cs.t_end)
        if m.any():
            L, W, Hh = (a[m] for a in self._cs_size)
            parts.append(
                ObjectStates(
                    cs.object_id[m],
                    np.full(int(m.sum()), car, dtype=np.int64),
                    cs.x_m[m],
                    cs.y_m[m],
                    cs.heading_rad[m],
                    L,
                    W,
                    Hh,
                    self._cs_rgb[m],
                )
            )
        return ObjectStates.concat(parts)


def _stall_extents(stalls: list[Polygon], heading_rad: FloatArray) -> FloatArray:
    """``(n, 2)``: each stall's extent along its heading and across it, metres."""
    ext = np.zeros((len(stalls), 2))
    for k, g in enumerate(stalls):  # one step per stall, at setup only
        xy = np.asarray(g.exterior.coords)
        c, s = math.cos(heading_rad[k]), math.sin(heading_rad[k])
        ext[k] = np.ptp(xy[:, 0] * c + xy[:, 1] * s), np.ptp(-xy[:, 0] * s + xy[:, 1] * c)
    return ext


def _inside_stall(
    jitter: FloatArray,
    heading_rad: FloatArray,
    extent_m: FloatArray,
    length_m: FloatArray,
    width_m: FloatArray,
) -> FloatArray:
    """``(n, 3)`` jitter ``(dx, dy, dheading)`` with the shift clipped to keep cars in stalls.

    The shift is taken into the stall's frame (along its heading, and across), each part
    clipped to the slack between the stall's extent on that axis (``extent_m``, from
    :func:`_stall_extents`) and the turned car's extent on it, and turned back. A car that
    does not fit its stall on an axis keeps no shift on that axis.
    """
    out = np.array(jitter, dtype=np.float64, copy=True)
    if len(out) == 0:
        return out
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    # The turned car's extents on the stall's axes (its heading jitter is out[:, 2]).
    tc, ts = np.abs(np.cos(out[:, 2])), np.abs(np.sin(out[:, 2]))
    slack_along = np.maximum(extent_m[:, 0] - (length_m * tc + width_m * ts), 0.0) / 2
    slack_across = np.maximum(extent_m[:, 1] - (width_m * tc + length_m * ts), 0.0) / 2
    a = np.clip(out[:, 0] * c + out[:, 1] * s, -slack_along, slack_along)
    b = np.clip(-out[:, 0] * s + out[:, 1] * c, -slack_across, slack_across)
    out[:, 0] = a * c - b * s
    out[:, 1] = a * s + b * c
    return out


def _peds(
    ids: IntArray, x: FloatArray, y: FloatArray, h: FloatArray, rgb: npt.NDArray[np.uint8], cls: int
) -> ObjectStates:
    n = len(ids)
    return ObjectStates(
        ids,
        np.full(n, cls, dtype=np.int64),
        x,
        y,
        h,
        np.full(n, 0.3),
        np.full(n, 0.5),
        np.full(n, 1.7),
        rgb,
    )
