"""The procedural city plan: roads, lanes, markings, lots, spots, buildings, trees.

Everything is built in the region's local frame (x east, y north, metres) as shapely
geometry, from a seed. The plan is a jittered grid of two-way streets; each street draws a
cross-section (lanes, an optional cycle lane and an optional kerbside parking lane per side,
then a kerb and a sidewalk). Blocks between streets become parking lots, buildings on grass,
or parks with trees.

Dimensions follow common street-design guidance, so that objects have believable sizes in
pixels: a 3.5 m traffic lane and a 1.8 m cycle lane (NACTO Urban Street Design Guide /
Urban Bikeway Design Guide: lanes 3.0-3.6 m, bike lanes 1.5-2.1 m), a 2.4 m parallel
parking lane with 6.0 m stalls, 2.5 x 5.0 m perpendicular lot stalls with 6.5 m aisles
(typical municipal parking codes), 0.15 m lane lines, 3 m dashes with 9 m gaps (MUTCD
section 3A.06: 10 ft dashes, 30 ft gaps), and continental crosswalks of 0.5 m bars
(MUTCD 3B.18: 12-24 in bars).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import Point, Polygon, box
from shapely.geometry.base import BaseGeometry

LANE_M = 3.5
CYCLE_M = 1.8
PARKING_LANE_M = 2.4
KERB_SPOT_LEN_M = 6.0
SIDEWALK_M = 3.0
LINE_M = 0.15
DASH_M, GAP_M = 3.0, 9.0
CROSSWALK_M = 3.0
BAR_M = 0.5
LOT_SPOT_W_M, LOT_SPOT_D_M, LOT_AISLE_M = 2.5, 5.0, 6.5
LOT_KINDS: tuple[str, ...] = ("residential", "office", "retail")


@dataclass(frozen=True)
class Road:
    """One straight two-way street across the whole world.

    ``axis`` is ``"ns"`` (constant x = ``center_m``) or ``"ew"`` (constant y).
    """

    id: int
    axis: str
    center_m: float
    lanes_per_dir: int
    cycle: bool
    parking: bool

    @property
    def half_lanes_m(self) -> float:
        return self.lanes_per_dir * LANE_M

    @property
    def half_carriageway_m(self) -> float:
        """Half the kerb-to-kerb width."""
        return self.half_lanes_m + CYCLE_M * self.cycle + PARKING_LANE_M * self.parking

    @property
    def half_full_m(self) -> float:
        """Half the width including both sidewalks."""
        return self.half_carriageway_m + SIDEWALK_M

    def rect(self, along: tuple[float, float], across: tuple[float, float]) -> Polygon:
        """A rectangle given as ranges along and across the road (across is from its centre)."""
        a0, a1 = sorted(along)
        c0, c1 = sorted(across)
        if self.axis == "ns":
            return box(self.center_m + c0, a0, self.center_m + c1, a1)
        return box(a0, self.center_m + c0, a1, self.center_m + c1)


@dataclass
class CityPlan:
    """The vector layers of a procedural city, in local metres.

    Lists of polygons are parallel to their attribute lists (``spot_lot``, ...).
    """

    bounds_m: tuple[float, float, float, float]
    roads: list[Road] = field(default_factory=list)
    carriageway: BaseGeometry = field(default_factory=Polygon)
    sidewalks: BaseGeometry = field(default_factory=Polygon)
    junctions: list[Polygon] = field(default_factory=list)
    cycle_lanes: list[Polygon] = field(default_factory=list)
    cycle_lane_road: list[int] = field(default_factory=list)
    crosswalks: list[Polygon] = field(default_factory=list)
    crosswalk_road: list[int] = field(default_factory=list)
    markings: list[tuple[Polygon, str]] = field(default_factory=list)
    lots: list[Polygon] = field(default_factory=list)
    lot_kind: list[str] = field(default_factory=list)
    spots: list[Polygon] = field(default_factory=list)
    spot_lot: list[int] = field(default_factory=list)  # -1 for kerbside spots
    spot_road: list[int] = field(default_factory=list)  # -1 for lot spots
    spot_heading_rad: list[float] = field(default_factory=list)
    buildings: list[Polygon] = field(default_factory=list)
    building_tint: list[float] = field(default_factory=list)
    building_ridge_ns: list[bool] = field(default_factory=list)
    parks: list[Polygon] = field(default_factory=list)
    grass: list[Polygon] = field(default_factory=list)
    tree_xy_m: list[tuple[float, float]] = field(default_factory=list)
    tree_r_m: list[float] = field(default_factory=list)
    pad_center_m: tuple[float, float] = (0.0, 0.0)


def _axis_positions(lo: float, hi: float, block_m: float, rng: np.random.Generator) -> list[float]:
    """Street centre lines from ``lo`` to ``hi``: a grid with +-15 % jitter in block length."""
    out: list[float] = []
    p = lo + block_m * rng.uniform(0.3, 0.6)
    while p < hi - 0.3 * block_m:
        out.append(float(p))
        p += block_m * rng.uniform(0.85, 1.15)
    return out


def build_plan(
    seed: int,
    size_m: tuple[float, float],
    block_m: float,
    lot_fraction: float,
    park_fraction: float,
    tree_density_per_100m2: float,
) -> CityPlan:
    """Generate the city plan for a seed (see the module docstring for the rules)."""
    rng = np.random.default_rng([seed, 1])
    w, h = size_m
    x0, y0, x1, y1 = -w / 2, -h / 2, w / 2, h / 2
    plan = CityPlan(bounds_m=(x0, y0, x1, y1))
    world = box(x0, y0, x1, y1)

    roads: list[Road] = []
    for axis, lo, hi in (("ns", x0, x1), ("ew", y0, y1)):
        for c in _axis_positions(lo, hi, block_m, rng):
            lanes = int(rng.choice([1, 2], p=[0.65, 0.35]))
            cycle = bool(rng.uniform() < 0.5)
            parking = bool(rng.uniform() < 0.6)
            roads.append(Road(len(roads), axis, c, lanes, cycle, parking))
    plan.roads = roads
    ns = [r for r in roads if r.axis == "ns"]
    ew = [r for r in roads if r.axis == "ew"]

    full_world = {"ns": (y0, y1), "ew": (x0, x1)}
    carriage = [
        r.rect(full_world[r.axis], (-r.half_carriageway_m, r.half_carriageway_m)) for r in roads
    ]
    full = [r.rect(full_world[r.axis], (-r.half_full_m, r.half_full_m)) for r in roads]
    plan.carriageway = shapely.union_all(carriage)
    full_u = shapely.union_all(full)
    plan.sidewalks = full_u.difference(plan.carriageway)
    for a in ns:
        for b in ew:
            plan.junctions.append(
                box(
                    a.center_m - a.half_carriageway_m,
                    b.center_m - b.half_carriageway_m,
                    a.center_m + a.half_carriageway_m,
                    b.center_m + b.half_carriageway_m,
                )
            )

    for r in roads:
        crossing = ew if r.axis == "ns" else ns
        lo, hi = full_world[r.axis]
        # Segment ends: the kerb lines of the crossing streets (or the world edge).
        ends = [(lo, False)]
        for cross in crossing:
            ends.append((cross.center_m - cross.half_carriageway_m, True))
            ends.append((cross.center_m + cross.half_carriageway_m, True))
        ends.append((hi, False))
        for (s0, j0), (s1, j1) in zip(ends[0::2], ends[1::2], strict=True):
            _street_segment(plan, r, s0, s1, j0, j1)

    blocks = world.difference(full_u)
    block_polys = [g for g in getattr(blocks, "geoms", [blocks]) if g.area > 200.0]
    block_polys.sort(key=lambda g: (round(g.centroid.y, 3), round(g.centroid.x, 3)))
    kinds = rng.uniform(size=len(block_polys))
    # The depot (landing pad) sits in the park nearest the world's centre.
    parks = [i for i, k in enumerate(kinds) if lot_fraction <= k < lot_fraction + park_fraction]
    depot = min(
        parks or range(len(block_polys)),
        key=lambda i: block_polys[i].centroid.distance(Point(0, 0)),
        default=-1,
    )
    if depot >= 0:
        c = block_polys[depot].centroid
        plan.pad_center_m = (float(c.x), float(c.y))
    pad_zone = Point(plan.pad_center_m).buffer(6.0)
    for k, blk in zip(kinds, block_polys, strict=True):
        if k < lot_fraction:
            _parking_lot(plan, blk, rng)
        elif k < lot_fraction + park_fraction:
            plan.parks.append(blk)
            _trees(plan, blk, tree_density_per_100m2, rng, avoid=pad_zone)
        else:
            _buildings(plan, blk, rng)
            _trees(
                plan,
                blk,
                tree_density_per_100m2 * 0.3,
                rng,
                avoid=shapely.union_all([*plan.buildings[-4:], pad_zone]),
            )
        plan.grass.append(blk)
    return plan


def _street_segment(plan: CityPlan, r: Road, s0: float, s1: float, j0: bool, j1: bool) -> None:
    """Markings, crosswalks, cycle lane and kerbside spots of one street between two junctions."""
    if s1 - s0 < 4.0:
        return
    hl = r.half_lanes_m
    hc = r.half_carriageway_m
    a0 = s0 + (CROSSWALK_M if j0 else 0.0)
    a1 = s1 - (CROSSWALK_M if j1 else 0.0)
    for j, band in ((j0, (s0, s0 + CROSSWALK_M)), (j1, (s1 - CROSSWALK_M, s1))):
        if not j:
            continue
        plan.crosswalks.append(r.rect(band, (-hc, hc)))
        plan.crosswalk_road.append(r.id)
        c = -hc + 0.25
        while c + BAR_M <= hc - 0.1:
            plan.markings.append((r.rect(band, (c, c + BAR_M)), "white"))
            c += 2 * BAR_M
        stop = (band[1] + 0.3, band[1] + 0.7) if band[0] == s0 else (band[0] - 0.7, band[0] - 0.3)
        plan.markings.append((r.rect(stop, (-hl, hl)), "white"))
    m0, m1 = a0 + 1.0, a1 - 1.0
    if m1 - m0 > 1.0:
        centre = "yellow"
        if r.lanes_per_dir == 2:
            plan.markings.append((r.rect((m0, m1), (-0.2, -0.05)), centre))
            plan.markings.append((r.rect((m0, m1), (0.05, 0.2)), centre))
            for off in (-LANE_M, LANE_M):
                for d0, d1 in _dashes(m0, m1):
                    plan.markings.append(
                        (r.rect((d0, d1), (off - LINE_M / 2, off + LINE_M / 2)), "white")
                    )
        else:
            for d0, d1 in _dashes(m0, m1):
                plan.markings.append((r.rect((d0, d1), (-LINE_M / 2, LINE_M / 2)), centre))
        for sgn in (-1.0, 1.0):
            e = sgn * hl
            plan.markings.append((r.rect((m0, m1), (e - LINE_M / 2, e + LINE_M / 2)), "white"))
    for sgn in (-1.0, 1.0):
        inner = hl
        if r.cycle:
            plan.cycle_lanes.append(r.rect((a0, a1), (sgn * inner, sgn * (inner + CYCLE_M))))
            plan.cycle_lane_road.append(r.id)
            if r.parking:
                e = sgn * (inner + CYCLE_M)
                plan.markings.append((r.rect((m0, m1), (e - LINE_M / 2, e + LINE_M / 2)), "white"))
            inner += CYCLE_M
        if r.parking:
            # No parking within 8 m of a crosswalk (a common sight-line rule).
            p0 = a0 + (8.0 if j0 else 2.0)
            p1 = a1 - (8.0 if j1 else 2.0)
            n = int((p1 - p0) // KERB_SPOT_LEN_M)
            # Vehicles park facing the traffic direction of their side (drive on the right).
            if r.axis == "ns":
                heading = np.pi / 2 if sgn > 0 else -np.pi / 2
            else:
                heading = 0.0 if sgn < 0 else np.pi
            for k in range(n):
                q0 = p0 + k * KERB_SPOT_LEN_M
                plan.spots.append(
                    r.rect(
                        (q0, q0 + KERB_SPOT_LEN_M), (sgn * inner, sgn * (inner + PARKING_LANE_M))
                    )
                )
                plan.spot_lot.append(-1)
                plan.spot_road.append(r.id)
                plan.spot_heading_rad.append(float(heading))
            for k in range(n + 1 if n else 0):
                q = p0 + k * KERB_SPOT_LEN_M
                plan.markings.append(
                    (
                        r.rect((q - 0.05, q + 0.05), (sgn * inner, sgn * (inner + PARKING_LANE_M))),
                        "white",
                    )
                )


def _dashes(a0: float, a1: float) -> list[tuple[float, float]]:
    out = []
    p = a0
    while p + DASH_M <= a1:
        out.append((p, p + DASH_M))
        p += DASH_M + GAP_M
    return out


def _parking_lot(plan: CityPlan, blk: Polygon, rng: np.random.Generator) -> None:
    """Fill a block with a lot: double rows of perpendicular stalls separated by aisles."""
    bx0, by0, bx1, by1 = blk.bounds
    lot = box(bx0 + 2.0, by0 + 2.0, bx1 - 2.0, by1 - 2.0)
    lot_id = len(plan.lots)
    plan.lots.append(lot)
    plan.lot_kind.append(str(LOT_KINDS[int(rng.integers(len(LOT_KINDS)))]))
    lx0, ly0, lx1, ly1 = lot.bounds
    y = ly0 + LOT_AISLE_M
    cols = np.arange(lx0 + 6.0, lx1 - 6.0 - LOT_SPOT_W_M + 1e-9, LOT_SPOT_W_M)
    while y + 2 * LOT_SPOT_D_M + LOT_AISLE_M <= ly1 + 1e-9:
        for row, heading in ((0, -np.pi / 2), (1, np.pi / 2)):
            ya = y + row * LOT_SPOT_D_M
            for cx in cols:
                spot = box(cx, ya, cx + LOT_SPOT_W_M, ya + LOT_SPOT_D_M)
                plan.spots.append(spot)
                plan.spot_lot.append(lot_id)
                plan.spot_road.append(-1)
                # Cars nose in from the aisle, so they face away from it.
                plan.spot_heading_rad.append(float(heading))
            for cx in [*cols, cols[-1] + LOT_SPOT_W_M] if len(cols) else []:
                plan.markings.append((box(cx - 0.06, ya, cx + 0.06, ya + LOT_SPOT_D_M), "white"))
        if len(cols):
            plan.markings.append(
                (
                    box(
                        cols[0],
                        y + LOT_SPOT_D_M - 0.06,
                        cols[-1] + LOT_SPOT_W_M,
                        y + LOT_SPOT_D_M + 0.06,
                    ),
                    "white",
                )
            )
        y += 2 * LOT_SPOT_D_M + LOT_AISLE_M


def _buildings(plan: CityPlan, blk: Polygon, rng: np.random.Generator) -> None:
    """Split a block into 2 x 2 parcels and put one rectangular building on each."""
    bx0, by0, bx1, by1 = blk.bounds
    xm = bx0 + (bx1 - bx0) * rng.uniform(0.4, 0.6)
    ym = by0 + (by1 - by0) * rng.uniform(0.4, 0.6)
    for px0, px1 in ((bx0, xm), (xm, bx1)):
        for py0, py1 in ((by0, ym), (ym, by1)):
            sx = rng.uniform(2.0, 6.0, size=2)
            sy = rng.uniform(2.0, 6.0, size=2)
            b = box(px0 + sx[0], py0 + sy[0], px1 - sx[1], py1 - sy[1])
            if b.is_empty or b.area < 40.0:
                continue
            plan.buildings.append(b)
            plan.building_tint.append(float(rng.uniform(0.7, 1.35)))
            plan.building_ridge_ns.append(bool((px1 - px0) < (py1 - py0)))


def _trees(
    plan: CityPlan,
    area: Polygon,
    density_per_100m2: float,
    rng: np.random.Generator,
    avoid: BaseGeometry,
) -> None:
    """Scatter tree canopies (radius 2-5 m) uniformly inside ``area``, away from ``avoid``."""
    inner = area.buffer(-3.0)
    if inner.is_empty:
        return
    x0, y0, x1, y1 = inner.bounds
    n = int(rng.poisson(density_per_100m2 * inner.area / 100.0))
    xs = rng.uniform(x0, x1, size=n)
    ys = rng.uniform(y0, y1, size=n)
    rs = rng.uniform(2.0, 5.0, size=n)
    pts = shapely.points(xs, ys)
    keep = shapely.contains(inner, pts) & ~shapely.intersects(avoid, shapely.buffer(pts, rs))
    for x, y, r in zip(xs[keep], ys[keep], rs[keep], strict=True):
        plan.tree_xy_m.append((float(x), float(y)))
        plan.tree_r_m.append(float(r))
