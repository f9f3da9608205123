"""The simulated world: a region, a procedural city plan and a lazily tiled basemap.

The basemap is a raster at ``resolution_m`` metres per pixel (5 cm by default, a little
coarser than a 1080p camera at 60 m, which sees 3.8 cm per pixel). It is never held whole: a
600 m square world at 5 cm/px would be 12 000 x 12 000 px (430 MB). Tiles of
``tile_px`` x ``tile_px`` pixels are rendered on demand from the vector layers and the
position-seeded texture (:mod:`skyquery.sim.texture`), kept in a bounded LRU cache, and are a
pure function of ``(seed, level, tile)``: any tile can be rendered alone, in any order, and
overlapping windows agree. Coarser pyramid levels (2x, 4x, ...) are averaged from finer tiles,
for cameras that fly high.

Pixel convention (as in :mod:`skyquery.geo.camera`): continuous, the global raster's top-left
corner is ``(0, 0)`` at world ``(x_min, y_max)``; column ``u`` grows east, row ``v`` south.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, ClassVar

import cv2
import numpy as np
import numpy.typing as npt
import shapely
import shapely.affinity
from shapely.geometry import Polygon, box
from shapely.geometry.base import BaseGeometry

from skyquery.arrays import FloatArray, Image
from skyquery.errors import ParamError
from skyquery.geo.crs import Region
from skyquery.sim.layout import CityPlan, build_plan
from skyquery.sim.ortho import OrthoSource, fine_detail
from skyquery.sim.table_file import read_table_file
from skyquery.sim.texture import MATERIAL_ID, paint_wear, shade_materials

_PAINT_RGB = {"white": (236.0, 234.0, 226.0), "yellow": (226.0, 186.0, 60.0)}
#: The sun's direction for shadows: shadows fall towards the north-east (a morning sun in
#: the south-west), in metres of offset per metre of object height.
SHADOW_DIR_M = (0.45, 0.35)


@dataclass(frozen=True)
class WorldParams:
    """How to build a procedural world.

    Parameters
    ----------
    seed : int
        Seeds the plan and every texture value.
    size_m : (float, float)
        Width (east) and height (north) in metres; at least 500 x 500 (the issue's
        minimum, about the coverage of a 15-minute survey flight at 60 m).
    resolution_m : float
        Basemap metres per pixel; 0.05 by default (finer than about 0.02 would need
        more tiles per frame than the renderer's speed target allows).
    tile_px : int
        Tile edge in pixels (a power of two between 64 and 2048).
    cache_tiles : int
        Tiles kept in memory per pyramid level (each is ``tile_px**2 * 3`` bytes).
    anchor_lon, anchor_lat : float
        WGS84 position of the world's centre. The default is a plausible mid-sized
        city grid (Columbus, Ohio, near the Aukerman test area).
    block_m : float
        Mean street spacing (70-250 m).
    lot_fraction, park_fraction : float
        Shares of blocks that become parking lots and parks; the rest get buildings.
    tree_density_per_100m2 : float
        Trees per 100 m2 in parks.
    name : str
        The region's name.
    """

    seed: int = 0
    size_m: tuple[float, float] = (600.0, 600.0)
    resolution_m: float = 0.05
    tile_px: int = 512
    cache_tiles: int = 96
    anchor_lon: float = -82.9988
    anchor_lat: float = 39.9612
    block_m: float = 110.0
    lot_fraction: float = 0.35
    park_fraction: float = 0.2
    tree_density_per_100m2: float = 0.6
    name: str = "simcity"

    def __post_init__(self) -> None:
        w, h = (float(v) for v in self.size_m)
        if not (w >= 500.0 and h >= 500.0 and math.isfinite(w * h)):
            raise ParamError(f"world size_m must be at least 500 x 500 m, got {self.size_m!r}")
        object.__setattr__(self, "size_m", (w, h))
        if not (0.01 <= float(self.resolution_m) <= 1.0):
            raise ParamError(
                f"world resolution_m must be in [0.01, 1] m/px, got {self.resolution_m!r}"
            )
        t = int(self.tile_px)
        if t != self.tile_px or t < 64 or t > 2048 or t & (t - 1):
            raise ParamError(
                f"world tile_px must be a power of two in [64, 2048], got {self.tile_px!r}"
            )
        if int(self.cache_tiles) < 4:
            raise ParamError(f"world cache_tiles must be >= 4, got {self.cache_tiles!r}")
        if not (70.0 <= float(self.block_m) <= 250.0):
            raise ParamError(f"world block_m must be in [70, 250] m, got {self.block_m!r}")
        lf, pf = float(self.lot_fraction), float(self.park_fraction)
        if not (lf >= 0.0 and pf >= 0.0 and lf + pf <= 1.0):
            raise ParamError(
                "world lot_fraction and park_fraction must be >= 0 with a sum <= 1, "
                f"got {self.lot_fraction!r} and {self.park_fraction!r}"
            )
        if not (0.0 <= float(self.tree_density_per_100m2) <= 5.0):
            raise ParamError(
                "world tree_density_per_100m2 must be in [0, 5], "
                f"got {self.tree_density_per_100m2!r}"
            )
        Region(self.name, self.anchor_lon, self.anchor_lat)  # validates the anchor

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "world") -> WorldParams:
        """Read a world description (the JSON of ``examples/worlds/*.json``)."""
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known - {"kind"})
        if unknown:
            raise ParamError(
                f"{source}: expected world keys among {sorted(known)}, got unknown {unknown}"
            )
        kw = dict(d)
        kind = kw.pop("kind", "procedural")
        if kind != "procedural":
            raise ParamError(
                f"{source}: WorldParams reads procedural worlds, got kind {kind!r} "
                "(use skyquery.sim.worldfile.load_world)"
            )
        if "size_m" in kw:
            s = kw["size_m"]
            kw["size_m"] = (float(s), float(s)) if isinstance(s, int | float) else tuple(s)
        try:
            return cls(**kw)
        except TypeError as e:
            raise ParamError(f"{source}: {e}") from e

    @classmethod
    def from_file(cls, path: str | Path) -> WorldParams:
        """Read a procedural world's ``.json`` or ``.toml`` file.

        :func:`skyquery.sim.worldfile.load_world` reads orthophoto worlds as well.
        """
        return cls.from_dict(read_table_file(path, "world"), source=str(path))

    @classmethod
    def from_json(cls, path: str | Path) -> WorldParams:
        """Read a world JSON file."""
        return cls.from_dict(read_table_file(path, "world"), source=str(path))


@dataclass(frozen=True)
class _DrawItem:
    order: int
    kind: str  # "label", "tint", "paint"
    value: float | str
    geom: BaseGeometry


@dataclass
class World:
    """A procedural city: region, vector layers and a lazily rendered, tiled basemap.

    With ``ortho`` (see :mod:`skyquery.sim.worldfile` and :mod:`skyquery.sim.ortho`), the
    basemap is a user's orthophoto with seeded fine detail, and the vector layers are its
    GeoJSON layers; ``params`` then gives the seed, resolution, tiling, anchor and size.

    Examples
    --------
    >>> w = World(WorldParams(seed=1))
    >>> tile = w.tile(0, 10, 10)
    >>> tile.shape
    (512, 512, 3)
    """

    params: WorldParams
    ortho: OrthoSource | None = None
    _cache: OrderedDict[tuple[int, int, int], Image] = field(
        default_factory=OrderedDict, init=False, repr=False
    )

    # ----- layers -------------------------------------------------------------------
    @cached_property
    def region(self) -> Region:
        """The region whose local frame the world is built in (centred on the anchor)."""
        p = self.params
        return Region(p.name, p.anchor_lon, p.anchor_lat)

    @cached_property
    def plan(self) -> CityPlan:
        """The vector layers (roads, lots, spots, markings, buildings, trees)."""
        if self.ortho is not None:
            return self.ortho.plan
        p = self.params
        return build_plan(
            p.seed,
            p.size_m,
            p.block_m,
            p.lot_fraction,
            p.park_fraction,
            p.tree_density_per_100m2,
        )

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` of the world in local metres."""
        return self.plan.bounds_m

    @property
    def pad_center_m(self) -> tuple[float, float]:
        """Centre of the landing pad (the depot) in local metres."""
        return self.plan.pad_center_m

    #: The landing pad's ArUco marker: dictionary, id and printed side length.
    aruco_dict: ClassVar[int] = cv2.aruco.DICT_4X4_50
    aruco_id: ClassVar[int] = 0
    aruco_side_m: ClassVar[float] = 1.0
    #: The white quiet zone around the marker, as a multiple of its side.
    aruco_quiet_scale: ClassVar[float] = 1.25

    @cached_property
    def _draw(self) -> tuple[list[_DrawItem], shapely.STRtree]:
        pl = self.plan
        items: list[_DrawItem] = []

        def add(kind: str, value: float | str, g: BaseGeometry) -> None:
            if not g.is_empty:
                items.append(_DrawItem(len(items), kind, value, g))

        if self.ortho is not None:
            # The photo shows roads, lots and buildings already; only the pad is added.
            return self._pad_items(items, add)

        add("label", MATERIAL_ID["kerb"], pl.sidewalks.intersection(pl.carriageway.buffer(0.3)))
        add("label", MATERIAL_ID["sidewalk"], pl.sidewalks.difference(pl.carriageway.buffer(0.3)))
        add("label", MATERIAL_ID["road"], pl.carriageway)
        for g in pl.cycle_lanes:
            add("label", MATERIAL_ID["cycle"], g)
        for g in pl.lots:
            add("label", MATERIAL_ID["lot"], g)
        # Building shadows (buildings are taken as 8 m tall), then roofs with a ridge: the
        # two roof halves get different brightness, as a pitched roof under a low sun does.
        sx, sy = SHADOW_DIR_M
        for b in pl.buildings:
            add("tint", 0.55, shapely.affinity.translate(b, 8.0 * sx, 8.0 * sy).union(b))
        for b, t, ridge_ns in zip(
            pl.buildings, pl.building_tint, pl.building_ridge_ns, strict=True
        ):
            x0, y0, x1, y1 = b.bounds
            add("label", MATERIAL_ID["roof"], b)
            if ridge_ns:
                xm = (x0 + x1) / 2
                halves = (box(x0, y0, xm, y1), box(xm, y0, x1, y1))
            else:
                ym = (y0 + y1) / 2
                halves = (box(x0, y0, x1, ym), box(x0, ym, x1, y1))
            add("tint", t * 0.82, halves[0])
            add("tint", t * 1.12, halves[1])
            add("tint", t * 1.35, b.exterior.buffer(0.25).intersection(b))
        for (x, y), r in zip(pl.tree_xy_m, pl.tree_r_m, strict=True):
            add("tint", 0.6, shapely.Point(x + r * sx, y + r * sy).buffer(r, 16))
        for (x, y), r in zip(pl.tree_xy_m, pl.tree_r_m, strict=True):
            c = shapely.Point(x, y)
            add("label", MATERIAL_ID["tree"], c.buffer(r, 16))
            add("tint", 0.75, c.buffer(r, 16))
            add("tint", 1.0, shapely.Point(x - 0.2 * r, y - 0.2 * r).buffer(0.7 * r, 16))
            add("tint", 1.2, shapely.Point(x - 0.35 * r, y - 0.35 * r).buffer(0.35 * r, 12))
        for g, colour in pl.markings:
            add("paint", colour, g)
        return self._pad_items(items, add)

    def _pad_items(
        self, items: list[_DrawItem], add: Callable[[str, float | str, BaseGeometry], None]
    ) -> tuple[list[_DrawItem], shapely.STRtree]:
        px, py = self.pad_center_m
        add("label", MATERIAL_ID["pad"], box(px - 2.5, py - 2.5, px + 2.5, py + 2.5))
        s = self.aruco_side_m / 2 * self.aruco_quiet_scale
        add("paint", "white", box(px - s, py - s, px + s, py + s))
        tree = shapely.STRtree([it.geom for it in items])
        return items, tree

    @cached_property
    def _aruco_bits(self) -> Image:
        d = cv2.aruco.getPredefinedDictionary(self.aruco_dict)
        # 6 x 6 cells: a 4 x 4 code inside a one-cell black border.
        return np.asarray(cv2.aruco.generateImageMarker(d, self.aruco_id, 6), dtype=np.uint8)

    # ----- raster geometry ------------------------------------------------------------
    def level_resolution_m(self, level: int) -> float:
        """Metres per pixel at a pyramid level (level 0 is ``resolution_m``)."""
        return self.params.resolution_m * (1 << level)

    def H_world_to_level_px(self, level: int) -> FloatArray:
        """Homography from world metres to a level's global continuous pixels."""
        res = self.level_resolution_m(level)
        x_min, _, _, y_max = self.bounds_m
        return np.array(
            [[1.0 / res, 0.0, -x_min / res], [0.0, -1.0 / res, y_max / res], [0.0, 0.0, 1.0]]
        )

    def tile_range(
        self, level: int, bounds_m: tuple[float, float, float, float]
    ) -> tuple[int, int, int, int]:
        """Inclusive tile index range ``(i0, j0, i1, j1)`` covering world bounds at a level."""
        res = self.level_resolution_m(level)
        x_min, _, _, y_max = self.bounds_m
        t = self.params.tile_px
        bx0, by0, bx1, by1 = bounds_m
        i0 = math.floor((bx0 - x_min) / res / t)
        i1 = math.floor((bx1 - x_min) / res / t)
        j0 = math.floor((y_max - by1) / res / t)
        j1 = math.floor((y_max - by0) / res / t)
        return i0, j0, i1, j1

    # ----- tiles --------------------------------------------------------------------
    def tile(self, level: int, i: int, j: int) -> Image:
        """The RGB tile ``(i, j)`` (column, row) of a pyramid level; cached, read-only.

        Tile ``(i, j)`` covers global pixels ``[i*T, (i+1)*T) x [j*T, (j+1)*T)`` of the
        level. Indices outside the world are valid (they show open grass).
        """
        if level < 0 or level > 6:
            raise ParamError(f"tile level must be in [0, 6], got {level}")
        key = (level, i, j)
        cached = self._cache.get(key)
        if cached is not None:
            self._cache.move_to_end(key)
            return cached
        img: Image
        if level == 0:
            img = self._render_tile(i, j)
        else:
            t = self.params.tile_px
            quad = np.empty((2 * t, 2 * t, 3), dtype=np.uint8)
            for dj in (0, 1):
                for di in (0, 1):
                    quad[dj * t : (dj + 1) * t, di * t : (di + 1) * t] = self.tile(
                        level - 1, 2 * i + di, 2 * j + dj
                    )
            img = np.asarray(cv2.resize(quad, (t, t), interpolation=cv2.INTER_AREA), dtype=np.uint8)
        img.setflags(write=False)
        self._cache[key] = img
        while len(self._cache) > self.params.cache_tiles * 2:
            self._cache.popitem(last=False)
        return img

    def window(self, level: int, i0: int, j0: int, i1: int, j1: int) -> Image:
        """Tiles ``i0..i1`` x ``j0..j1`` (inclusive) of a level, stitched into one image."""
        t = self.params.tile_px
        out = np.empty(((j1 - j0 + 1) * t, (i1 - i0 + 1) * t, 3), dtype=np.uint8)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                out[(j - j0) * t : (j - j0 + 1) * t, (i - i0) * t : (i - i0 + 1) * t] = self.tile(
                    level, i, j
                )
        return out

    def _render_tile(self, i: int, j: int) -> Image:
        p = self.params
        t = p.tile_px
        res = p.resolution_m
        col0, row0 = i * t, j * t
        x_min, _, _, y_max = self.bounds_m
        tx0 = x_min + col0 * res
        ty1 = y_max - row0 * res
        tile_box = box(tx0 - 1.0, ty1 - t * res - 1.0, tx0 + t * res + 1.0, ty1 + 1.0)
        items, tree = self._draw
        idx = np.sort(tree.query(tile_box))
        labels = np.full((t, t), MATERIAL_ID["grass"], dtype=np.uint8)
        tint = np.ones((t, t), dtype=np.float32)
        paint = {c: np.zeros((t, t), dtype=np.uint8) for c in _PAINT_RGB}

        def to_px(g: BaseGeometry) -> list[npt.NDArray[np.int32]]:
            rings = []
            for poly in getattr(g, "geoms", [g]):
                if not isinstance(poly, Polygon) or poly.is_empty:
                    continue
                for ring in (poly.exterior, *poly.interiors):
                    xy = np.asarray(ring.coords, dtype=np.float64)
                    # Continuous pixel -> cv2 index coordinates (-0.5), 4 bits of sub-pixel.
                    u = (xy[:, 0] - tx0) / res - 0.5
                    v = (ty1 - xy[:, 1]) / res - 0.5
                    rings.append(np.round(np.column_stack([u, v]) * 16).astype(np.int32))
            return rings

        for k in idx:
            it = items[int(k)]
            rings = to_px(it.geom.intersection(tile_box))
            if not rings:
                continue
            if it.kind == "label":
                cv2.fillPoly(labels, rings, int(it.value), lineType=cv2.LINE_8, shift=4)
            elif it.kind == "tint":
                cv2.fillPoly(tint, rings, float(it.value), lineType=cv2.LINE_8, shift=4)
            else:
                cv2.fillPoly(paint[str(it.value)], rings, 255, lineType=cv2.LINE_AA, shift=4)
        if self.ortho is None:
            rgb = shade_materials(labels, tint, col0, row0, p.seed)
        else:
            rgb = self._ortho_tile(labels, tint, col0, row0, tx0, ty1)
        wear = paint_wear(col0, row0, t, t, p.seed)
        for colour, mask in paint.items():
            if not mask.any():
                continue
            a = (mask.astype(np.float32) * np.float32(1.0 / 255.0) * wear)[..., None]
            blend = rgb * (1.0 - a) + np.asarray(_PAINT_RGB[colour], dtype=np.float32) * a
            rgb = blend.astype(np.float32, copy=False)
        self._draw_marker(rgb, tx0, ty1)
        return np.clip(rgb, 0.0, 255.0).astype(np.uint8)

    def _ortho_tile(
        self,
        labels: npt.NDArray[np.uint8],
        tint: npt.NDArray[np.float32],
        col0: int,
        row0: int,
        tx0: float,
        ty1: float,
    ) -> npt.NDArray[np.float32]:
        """The photo, bicubically upsampled, times seeded detail; grass where it has no data."""
        if self.ortho is None:  # pragma: no cover - only called for orthophoto worlds
            raise RuntimeError("not an orthophoto world")
        p = self.params
        t = p.tile_px
        win = self.ortho.photo.window(tx0, ty1, p.resolution_m, t, t)
        a = win[..., 3].astype(np.float32) * np.float32(1.0 / 255.0)
        a[labels == MATERIAL_ID["pad"]] = 0.0
        photo = win[..., :3].astype(np.float32)
        if self.ortho.detail > 0:
            photo *= fine_detail(col0, row0, t, t, p.seed, self.ortho.detail)[..., None]
        if float(a.min()) >= 1.0:
            return photo
        base = shade_materials(labels, tint, col0, row0, p.seed)
        return np.asarray(base * (1.0 - a[..., None]) + photo * a[..., None], dtype=np.float32)

    def _draw_marker(self, rgb: npt.NDArray[np.float32], tx0: float, ty1: float) -> None:
        """Paint the landing pad's ArUco marker (black and white cells) where it falls."""
        p = self.params
        t, res = p.tile_px, p.resolution_m
        px, py = self.pad_center_m
        half = self.aruco_side_m / 2
        c0 = math.floor((px - half - tx0) / res)
        c1 = math.ceil((px + half - tx0) / res)
        r0 = math.floor((ty1 - (py + half)) / res)
        r1 = math.ceil((ty1 - (py - half)) / res)
        c0, r0 = max(c0, 0), max(r0, 0)
        c1, r1 = min(c1, t), min(r1, t)
        if c0 >= c1 or r0 >= r1:
            return
        x = tx0 + (np.arange(c0, c1) + 0.5) * res
        y = ty1 - (np.arange(r0, r1) + 0.5) * res
        cells = self._aruco_bits.shape[0]
        ci = np.floor((x - (px - half)) / self.aruco_side_m * cells).astype(np.int64)
        ri = np.floor(((py + half) - y) / self.aruco_side_m * cells).astype(np.int64)
        okc = (ci >= 0) & (ci < cells)
        okr = (ri >= 0) & (ri < cells)
        cols = np.arange(c0, c1)[okc]
        rows = np.arange(r0, r1)[okr]
        if not len(cols) or not len(rows):
            return
        bits = self._aruco_bits[np.ix_(ri[okr], ci[okc])].astype(np.float32)
        val = 20.0 + bits * (225.0 / 255.0)
        rgb[np.ix_(rows, cols)] = val[..., None]

    def clear_cache(self) -> None:
        """Drop every cached tile."""
        self._cache.clear()
