"""Map tiles: the region rasters (basemap) and the aligned flights (orthomosaic), as XYZ PNGs.

``/tiles/{z}/{x}/{y}.png`` is a 256x256 RGBA tile in the Web-Mercator "slippy map" scheme
Leaflet uses. Each tile pixel's centre goes from EPSG:3857 into the region's local frame with
pyproj (no hand-written projection), then:

* **basemap**: the region's stored layers (``store.layers``: PNG masks with world files in
  region metres) are sampled at the pixel, nearest neighbour, each painted in its colour of
  :data:`LAYER_COLOURS` over a ground colour wherever a layer's raster reaches;
* **ortho**: the aligned frames whose footprints meet the tile are warped by the inverse of
  their ``H_img_to_world`` (nearest neighbour; at most :data:`MAX_ORTHO_FRAMES` per tile,
  those nearest the tile's centre, the nearest painted last).

Everything derived from the store (layers, frames, decoded video frames, finished tiles) is
cached and keyed by the server's ``generation``, which an ingest or a finished run bumps.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely
from PIL import Image
from pyproj import Transformer

from skyquery.errors import NotFoundError, ParamError, SkyQueryError
from skyquery.flight.video import open_frames
from skyquery.geo.crs import Region
from skyquery.geo.raster import read_world_file
from skyquery.server.cache import LRUCache
from skyquery.store.catalog import Catalog
from skyquery.store.layers import export_region_layers

#: Tile side, pixels.
TILE_PX = 256
#: The deepest zoom served.
MAX_ZOOM = 24
#: Half the side of the Web-Mercator square, metres (EPSG:3857's bounds).
MERCATOR_HALF_M = 20037508.342789244
#: Tile layers a client may ask for.
TILE_LAYERS: tuple[str, ...] = ("basemap", "ortho")
#: The colour of each layer the simulator writes (RGBA); other layers get :data:`OTHER_COLOUR`.
LAYER_COLOURS: dict[str, tuple[int, int, int, int]] = {
    "roads": (110, 110, 110, 255),
    "cycling-lanes": (196, 72, 62, 255),
    "crosswalks": (250, 250, 250, 255),
    "parking-stalls": (66, 120, 200, 255),
}
OTHER_COLOUR = (150, 110, 170, 255)
GROUND_COLOUR = (226, 223, 212, 255)
#: The most video frames warped into one tile.
MAX_ORTHO_FRAMES = 4
#: Finished tiles, decoded frames kept in memory.
TILE_CACHE = 1024
FRAME_CACHE = 64


def check_tile(z: int, x: int, y: int) -> None:
    """NotFoundError unless ``z`` is 0..MAX_ZOOM and ``x``, ``y`` lie on that zoom's grid."""
    if not 0 <= z <= MAX_ZOOM or not (0 <= x < 2**z and 0 <= y < 2**z):
        raise NotFoundError(
            f"expected a tile with z in 0..{MAX_ZOOM} and x, y in 0..2^z-1, got {z}/{x}/{y}"
        )


def parse_layers(text: str | None) -> tuple[str, ...]:
    """``"basemap,ortho"`` as a tuple of known tile layers (default: all)."""
    if text is None or not text.strip():
        return TILE_LAYERS
    names = tuple(dict.fromkeys(t.strip() for t in text.split(",") if t.strip()))
    bad = [n for n in names if n not in TILE_LAYERS]
    if bad or not names:
        raise ParamError(f"expected layers among {', '.join(TILE_LAYERS)}, got {text!r}")
    return names


def tile_centres_3857(
    z: int, x: int, y: int
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """EPSG:3857 metres of each pixel centre of tile ``z/x/y``, as (rows, cols) arrays."""
    side_m = 2.0 * MERCATOR_HALF_M / 2**z
    k = (np.arange(TILE_PX) + 0.5) / TILE_PX
    ex = -MERCATOR_HALF_M + (x + k) * side_m
    ny = MERCATOR_HALF_M - (y + k) * side_m
    return np.meshgrid(ex, ny)


@dataclass(frozen=True)
class _Layer:
    name: str
    mask: npt.NDArray[np.bool_]
    inv: Any  # Affine: metres -> pixel corners
    bounds_m: tuple[float, float, float, float]


@dataclass(frozen=True)
class _Frames:
    flight_id: str
    media: str
    fps: float
    frame_idx: npt.NDArray[np.int64]
    H_world_to_img: npt.NDArray[np.float64]
    bounds_m: npt.NDArray[np.float64]  # (n, 4)
    centre_m: npt.NDArray[np.float64]  # (n, 2)


class TileRenderer:
    """Renders and caches tiles from one store (see the module docstring)."""

    def __init__(self, catalog: Catalog, cache_dir: Path, generation: Callable[[], int]) -> None:
        self.catalog = catalog
        self.cache_dir = cache_dir
        self.generation = generation
        self._tiles = LRUCache(TILE_CACHE)
        self._data = LRUCache(256)
        self._images = LRUCache(FRAME_CACHE)
        self._transformers = LRUCache(64)
        # Regions with their layers on disk, not in the store (the demo's simulated city,
        # whose flights carry no video to ingest): name -> (region, layers folder).
        self._attached: dict[str, tuple[Region, Path]] = {}

    # ----- data from the store ----------------------------------------------------------
    def attach_region(self, region: Region, layers_dir: Path) -> None:
        """Serve ``region`` with the layers in ``layers_dir`` (``<name>.png`` + ``.pgw``,
        what :func:`skyquery.sim.layers.write_layers` writes) beside the store's regions;
        a stored region of that name keeps its own layers."""
        self._attached[region.name] = (region, Path(layers_dir))
        self._data.clear()

    def regions(self) -> list[Region]:
        """The store's regions and the attached ones, by name."""

        def load() -> list[Region]:
            stored = {r.name: r for r in self.catalog.list_regions()}
            extra = {n: r for n, (r, _) in self._attached.items() if n not in stored}
            return [v for _, v in sorted({**stored, **extra}.items())]

        return self._data.get(("regions", self.generation()), load)

    def region(self, name: str) -> Region:
        """One region (stored or attached); NotFoundError when there is none."""
        for r in self.regions():
            if r.name == name:
                return r
        raise NotFoundError(f"expected a region {name!r}, found none")

    def layer_files(self, region: Region) -> list[Path]:
        """The region's layer PNGs (each with its ``.pgw``), by name, from the store or,
        for an attached region, from its folder."""
        return self._data.get(
            ("layer-files", region.name, self.generation()), lambda: self._layer_files(region)
        )

    def _layer_files(self, region: Region) -> list[Path]:
        stored = {r.name for r in self.catalog.list_regions()}
        if region.name in self._attached and region.name not in stored:
            folder = self._attached[region.name][1]
            return sorted(p for p in folder.glob("*.png") if p.with_suffix(".pgw").is_file())
        dest = self.cache_dir / "layers" / f"{region.name}-{self.generation()}"
        files = export_region_layers(self.catalog, region.name, dest, overwrite=True)
        return [p for p in files if p.suffix == ".png"]

    def layers(self, region: Region) -> list[_Layer]:
        """The region's layers as masks (exported once per generation)."""
        return self._data.get(
            ("layers", region.name, self.generation()), lambda: self._load_layers(region)
        )

    def _load_layers(self, region: Region) -> list[_Layer]:
        out = []
        for png in self.layer_files(region):
            with Image.open(png) as im:
                arr = np.asarray(im.convert("L"))
            aff = read_world_file(png.with_suffix(".pgw"))
            h, w = arr.shape
            xs = [aff.c, aff.c + aff.a * w]
            ys = [aff.f, aff.f + aff.e * h]
            out.append(_Layer(png.stem, arr > 0, ~aff, (min(xs), min(ys), max(xs), max(ys))))
        return out

    def frames(self, region: Region) -> list[_Frames]:
        """The aligned frames of the region's flights (those with a homography)."""
        return self._data.get(
            ("frames", region.name, self.generation()), lambda: self._load_frames(region)
        )

    def _load_frames(self, region: Region) -> list[_Frames]:
        out = []
        for rec in self.catalog.list_flights():
            if rec.region != region.name or not rec.media_path:
                continue
            ft = self.catalog.get_frames(rec.id)
            H = np.asarray(ft.H_img_to_world, dtype=np.float64).reshape(-1, 3, 3)
            ok: npt.NDArray[np.bool_] = np.asarray(np.isfinite(H).all(axis=(1, 2)))
            if not ok.any():
                continue
            ok[ok] = np.abs(np.linalg.det(H[ok])) > 1e-12
            if not ok.any():
                continue
            H = H[ok]
            w, h = int(rec.width_px or 0), int(rec.height_px or 0)
            corners = np.array([[0, 0, 1], [w, 0, 1], [w, h, 1], [0, h, 1]], dtype=np.float64)
            world = np.einsum("nij,kj->nki", H, corners)
            world = world[..., :2] / world[..., 2:3]
            bounds = np.concatenate([world.min(axis=1), world.max(axis=1)], axis=1)
            out.append(
                _Frames(
                    flight_id=rec.id,
                    media=rec.media_path,
                    fps=float(rec.fps or 1.0),
                    frame_idx=np.asarray(ft.frame_idx, dtype=np.int64)[ok],
                    H_world_to_img=np.asarray(np.linalg.inv(H), dtype=np.float64),
                    bounds_m=bounds,
                    centre_m=world.mean(axis=1),
                )
            )
        return out

    def _image(self, frames: _Frames, frame_idx: int) -> npt.NDArray[np.uint8]:
        def decode() -> npt.NDArray[np.uint8]:
            with open_frames(frames.media, frames.fps) as src:
                return np.ascontiguousarray(src.read(frame_idx).image[..., ::-1])

        return self._images.get((frames.media, frame_idx), decode)

    def _to_local(self, region: Region) -> Transformer:
        return self._transformers.get(
            ("3857", region.name, region.anchor_lon, region.anchor_lat),
            lambda: Transformer.from_crs("EPSG:3857", region.crs, always_xy=True),
        )

    # ----- rendering ------------------------------------------------------------------
    def render(self, z: int, x: int, y: int, layers: tuple[str, ...], region: str | None) -> bytes:
        """The PNG of tile ``z/x/y`` with ``layers`` for one region (None: every region)."""
        check_tile(z, x, y)
        if region is not None and region not in {r.name for r in self.regions()}:
            raise NotFoundError(f"expected a region {region!r} in the store, found none")
        key = (z, x, y, layers, region, self.generation())
        return self._tiles.get(key, lambda: self._render(z, x, y, layers, region))

    def _render(self, z: int, x: int, y: int, layers: tuple[str, ...], region: str | None) -> bytes:
        rgba = np.zeros((TILE_PX, TILE_PX, 4), dtype=np.uint8)
        ex, ny = tile_centres_3857(z, x, y)
        for reg in self.regions():
            if region is not None and reg.name != region:
                continue
            lay = self.layers(reg) if "basemap" in layers else []
            frs = self.frames(reg) if "ortho" in layers else []
            if not lay and not frs:
                continue
            xm, ym = self._to_local(reg).transform(ex, ny)
            xm, ym = np.asarray(xm), np.asarray(ym)
            tile_box = (float(xm.min()), float(ym.min()), float(xm.max()), float(ym.max()))
            self._paint_layers(rgba, xm, ym, [la for la in lay if _meets(la.bounds_m, tile_box)])
            self._paint_frames(rgba, xm, ym, frs, tile_box)
        buf = io.BytesIO()
        # Tiles are cached once rendered: compress well, they cross the wire many times.
        Image.fromarray(rgba, "RGBA").save(buf, format="PNG", compress_level=6)
        return buf.getvalue()

    def _paint_layers(
        self, rgba: npt.NDArray[np.uint8], xm: Any, ym: Any, layers: list[_Layer]
    ) -> None:
        for la in layers:
            inv = la.inv
            col = inv.a * xm + inv.b * ym + inv.c
            row = inv.d * xm + inv.e * ym + inv.f
            c = np.floor(col).astype(np.int64)
            r = np.floor(row).astype(np.int64)
            h, w = la.mask.shape
            inside = (c >= 0) & (c < w) & (r >= 0) & (r < h)
            rgba[inside & (rgba[..., 3] == 0)] = GROUND_COLOUR
            hit = np.zeros_like(inside)
            hit[inside] = la.mask[r[inside], c[inside]]
            rgba[hit] = LAYER_COLOURS.get(la.name, OTHER_COLOUR)

    def _paint_frames(self, rgba: npt.NDArray[np.uint8], xm: Any, ym: Any, flights: list[_Frames],
                      tile_box: tuple[float, float, float, float]) -> None:  # fmt: skip
        cx, cy = (tile_box[0] + tile_box[2]) / 2, (tile_box[1] + tile_box[3]) / 2
        cands: list[tuple[float, _Frames, int]] = []
        for fr in flights:
            b = fr.bounds_m
            meets = (
                (b[:, 0] <= tile_box[2])
                & (b[:, 2] >= tile_box[0])
                & (b[:, 1] <= tile_box[3])
                & (b[:, 3] >= tile_box[1])
            )
            for k in np.flatnonzero(meets):
                d = float(np.hypot(fr.centre_m[k, 0] - cx, fr.centre_m[k, 1] - cy))
                cands.append((d, fr, int(k)))
        cands.sort(key=lambda c: c[0])
        pts = np.stack([xm.ravel(), ym.ravel(), np.ones(xm.size)])
        for _, fr, pos in reversed(cands[:MAX_ORTHO_FRAMES]):
            try:
                img = self._image(fr, int(fr.frame_idx[pos]))
            except SkyQueryError:  # the video is gone: the frame is left out
                continue
            uvw = fr.H_world_to_img[pos] @ pts
            with np.errstate(divide="ignore", invalid="ignore"):
                u = uvw[0] / uvw[2]
                v = uvw[1] / uvw[2]
            h, w = img.shape[:2]
            ok = (
                np.isfinite(u)
                & np.isfinite(v)
                & (u >= 0)
                & (u < w)
                & (v >= 0)
                & (v < h)
                & (uvw[2] > 0)
            )
            flat = rgba.reshape(-1, 4)
            idx = np.flatnonzero(ok)
            flat[idx, :3] = img[v[idx].astype(np.int64), u[idx].astype(np.int64)]
            flat[idx, 3] = 255


def _meets(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> bool:
    return a[0] <= b[2] and a[2] >= b[0] and a[1] <= b[3] and a[3] >= b[1]


def region_bounds_lonlat(renderer: TileRenderer, region: Region) -> list[float] | None:
    """``[w, s, e, n]`` of a region's layers and aligned frames, or None when it has neither."""
    boxes = [la.bounds_m for la in renderer.layers(region)]
    for fr in renderer.frames(region):
        b = fr.bounds_m
        boxes.append(
            (float(b[:, 0].min()), float(b[:, 1].min()), float(b[:, 2].max()), float(b[:, 3].max()))
        )
    if not boxes:
        return None
    arr = np.asarray(boxes)
    box = shapely.box(arr[:, 0].min(), arr[:, 1].min(), arr[:, 2].max(), arr[:, 3].max())
    xs, ys = np.asarray(box.exterior.coords).T
    lon, lat = region.to_lonlat(xs, ys)
    return [float(np.min(lon)), float(np.min(lat)), float(np.max(lon)), float(np.max(lat))]
