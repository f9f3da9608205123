"""Worlds built from a user's orthophoto, plus vector layers from GeoJSON.

An orthophoto is placed in the region's local frame in one of two ways:

* a **georeferenced GeoTIFF** (any CRS) is reprojected with rasterio
  (:func:`skyquery.geo.raster.read_geotiff`) onto a north-up local grid at its own
  resolution; the region's anchor defaults to the raster's centre;
* a **PNG** (or JPEG) with a known ``image_resolution_m`` is centred on the anchor, north up.

User orthophotos are usually much coarser than a drone camera at 60 m (3.8 cm/px): the
Aukerman mosaic is 0.45 m/px. The basemap samples the photo bicubically at the world's
``resolution_m`` (5 cm), which alone gives smooth, blurry ground with nothing for SIFT to
hold on to, and then multiplies in seeded, position-hashed fine detail (the same value noise
and grain as the procedural texture, :mod:`skyquery.sim.texture`). The large-scale layout,
colours and features are the photo's; everything finer than about one photo pixel is
invented. docs/simulator.md says what that does to realism.

Vector layers (all optional) come from GeoJSON via
:func:`skyquery.geo.vector.load_geojson_local`: ``spots``, ``lots``, ``cycle_lanes``,
``crosswalks`` and ``buildings`` polygons. They give the agents somewhere to be (parked
cars in spots, cars stopped in cycle lanes). An orthophoto world has no street graph, so it
has no moving cars or sidewalk pedestrians.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import rasterio
import rasterio.warp
import shapely
from PIL import Image, UnidentifiedImageError
from rasterio.errors import RasterioError
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from skyquery.errors import ParamError, RasterError
from skyquery.geo.crs import Region
from skyquery.geo.grid import Grid
from skyquery.geo.raster import ResampleParams, read_geotiff
from skyquery.geo.vector import load_geojson_local
from skyquery.sim.layout import LOT_KINDS, CityPlan
from skyquery.sim.texture import fbm, grain

Image8 = npt.NDArray[np.uint8]

#: The GeoJSON layers an orthophoto world reads.
LAYER_NAMES: tuple[str, ...] = ("spots", "lots", "cycle_lanes", "crosswalks", "buildings")
_GEOTIFF_SUFFIXES = (".tif", ".tiff", ".gtiff")


@dataclass(frozen=True)
class OrthoParams:
    """Where the orthophoto and its layers are, and how fine detail is added.

    Parameters
    ----------
    image : str
        The orthophoto file: a GeoTIFF, or a PNG/JPEG with ``image_resolution_m``.
    image_resolution_m : float or None
        Metres per pixel of a PNG/JPEG (required for those; a GeoTIFF has its own).
    detail : float
        Strength of the seeded fine detail (1 is the default look, 0 turns it off).
    nodata_white : bool
        Treat pure white areas that touch the image border as no data (OpenDroneMap mosaics
        fill with white); no-data and everything outside the photo shows procedural grass.
    layers : mapping of str to str
        GeoJSON files per layer name (:data:`LAYER_NAMES`).
    layers_crs : str or None
        CRS of the layers: None for WGS84 lon/lat (RFC 7946), ``"local"`` for region metres,
        or anything pyproj reads.
    lot_kind : str
        The kind of every lot (``residential``, ``office`` or ``retail``), which picks the
        time-of-day profile of its parked cars.
    pad_xy_m : (float, float)
        Landing pad centre in local metres.
    """

    image: str
    image_resolution_m: float | None = None
    detail: float = 1.0
    nodata_white: bool = True
    layers: Mapping[str, str] = field(default_factory=dict)
    layers_crs: str | None = None
    lot_kind: str = "retail"
    pad_xy_m: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if not isinstance(self.image, str) or not self.image:
            raise ParamError(f"orthophoto world needs an 'image' path, got {self.image!r}")
        r = self.image_resolution_m
        if r is not None and not (isinstance(r, int | float) and 0.005 <= float(r) <= 50.0):
            raise ParamError(f"image_resolution_m must be in [0.005, 50] m/px, got {r!r}")
        if not (0.0 <= float(self.detail) <= 4.0):
            raise ParamError(f"orthophoto detail must be in [0, 4], got {self.detail!r}")
        unknown = sorted(set(self.layers) - set(LAYER_NAMES))
        if unknown:
            raise ParamError(
                f"expected orthophoto layers among {list(LAYER_NAMES)}, got unknown {unknown}"
            )
        if self.lot_kind not in LOT_KINDS:
            raise ParamError(f"lot_kind must be one of {list(LOT_KINDS)}, got {self.lot_kind!r}")
        try:
            px, py = (float(v) for v in self.pad_xy_m)
        except (TypeError, ValueError) as e:
            raise ParamError(f"pad_xy_m must be two numbers, got {self.pad_xy_m!r}") from e
        object.__setattr__(self, "pad_xy_m", (px, py))
        object.__setattr__(self, "layers", dict(self.layers))


@dataclass(frozen=True)
class Orthophoto:
    """An orthophoto placed north-up in a region's local frame.

    Parameters
    ----------
    rgba : (H, W, 4) uint8
        Colour plus validity (alpha 0 = no data); row 0 is north.
    bounds_m : (x_min, y_min, x_max, y_max)
        Outer edges of the image in local metres.
    resolution_m : float
        Metres per pixel.
    source : str
        The file it came from.
    """

    rgba: Image8
    bounds_m: tuple[float, float, float, float]
    resolution_m: float
    source: str

    @property
    def size_m(self) -> tuple[float, float]:
        """Width and height in metres."""
        x0, y0, x1, y1 = self.bounds_m
        return x1 - x0, y1 - y0

    def pixel_to_local(self, uv_px: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Continuous image pixels (``(0, 0)`` = top-left corner) to local metres."""
        uv = np.atleast_2d(np.asarray(uv_px, dtype=np.float64))
        x0, _, _, y1 = self.bounds_m
        r = self.resolution_m
        return np.column_stack([x0 + uv[:, 0] * r, y1 - uv[:, 1] * r])

    def window(self, x0_m: float, y1_m: float, res_m: float, width: int, height: int) -> Image8:
        """RGBA resampled (bicubic) onto a north-up window with top-left corner ``(x0_m, y1_m)``.

        Output pixel ``(c, r)`` is centred at ``(x0_m + (c + 0.5) res, y1_m - (r + 0.5) res)``;
        outside the photo the alpha is 0.
        """
        ox0, _, _, oy1 = self.bounds_m
        s = res_m / self.resolution_m
        # cv2 index coordinates: source index = continuous - 0.5.
        M = np.array(
            [
                [s, 0.0, (x0_m - ox0) / self.resolution_m + 0.5 * s - 0.5],
                [0.0, s, (oy1 - y1_m) / self.resolution_m + 0.5 * s - 0.5],
            ]
        )
        out = cv2.warpAffine(
            self.rgba,
            M,
            (width, height),
            flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=(0, 0, 0, 0),
        )
        return np.asarray(out, dtype=np.uint8)


@dataclass(frozen=True)
class OrthoSource:
    """What a :class:`~skyquery.sim.world.World` built from an orthophoto holds beside params."""

    photo: Orthophoto
    plan: CityPlan
    detail: float = 1.0


def fine_detail(col0: int, row0: int, width: int, height: int, seed: int, strength: float) -> Any:
    """Multiplicative fine detail (mean 1) for a window of the global basemap raster.

    Value noise with 16, 7 and 3 px cells (0.8, 0.35 and 0.15 m at 5 cm/px) at +-12 %, and
    per-pixel grain at +-7 %, times ``strength``: the scales a 0.45 m/px photo cannot hold.
    """
    f = fbm(col0, row0, width, height, (16, 7, 3), seed * 31 + 11, gain=0.75)
    g = grain(col0, row0, width, height, seed * 31 + 12)
    return 1.0 + np.float32(strength) * (np.float32(0.5) * f + np.float32(0.14) * g)


def resolve_path(p: str, base_dirs: tuple[Path, ...]) -> Path:
    """A file path: absolute as given, else the first of ``base_dirs / p`` that exists."""
    path = Path(p)
    if path.is_absolute():
        return path
    for b in base_dirs:
        cand = b / path
        if cand.exists():
            return cand
    return base_dirs[0] / path if base_dirs else path


def load_orthophoto(
    params: OrthoParams,
    anchor_lonlat: tuple[float, float] | None,
    base_dirs: tuple[Path, ...] = (Path.cwd(),),
) -> tuple[Orthophoto, tuple[float, float]]:
    """Read and place the orthophoto; returns it and the region anchor to use.

    A PNG/JPEG is centred on ``anchor_lonlat`` (which must then be given). A GeoTIFF's
    anchor is ``anchor_lonlat`` when given, else the raster's centre.
    """
    file = resolve_path(params.image, base_dirs)
    if not file.is_file():
        tried = ", ".join(str(b / params.image) for b in base_dirs)
        raise RasterError(
            f"expected an orthophoto file at {params.image} (tried {tried}), found none"
        )
    if file.suffix.lower() in _GEOTIFF_SUFFIXES:
        return _load_geotiff(file, params, anchor_lonlat)
    if params.image_resolution_m is None:
        raise ParamError(
            f"{file}: a PNG or JPEG orthophoto needs image_resolution_m (metres per pixel), "
            "got none"
        )
    if anchor_lonlat is None:
        raise ParamError(f"{file}: a PNG or JPEG orthophoto needs an anchor, got none")
    try:
        with Image.open(file) as im:
            rgba = np.asarray(im.convert("RGBA"), dtype=np.uint8).copy()
    except (UnidentifiedImageError, OSError) as e:
        raise RasterError(f"expected a readable image at {file}, got: {e}") from e
    _mask_white(rgba, params)
    h, w = rgba.shape[:2]
    r = float(params.image_resolution_m)
    bounds = (-w * r / 2, -h * r / 2, w * r / 2, h * r / 2)
    return Orthophoto(rgba, bounds, r, str(file)), anchor_lonlat


def _load_geotiff(
    file: Path, params: OrthoParams, anchor_lonlat: tuple[float, float] | None
) -> tuple[Orthophoto, tuple[float, float]]:
    try:
        with rasterio.open(file) as ds:
            if ds.crs is None:
                raise RasterError(
                    f"expected a georeferenced GeoTIFF with a CRS in {file}, found none"
                )
            count, width, height = ds.count, ds.width, ds.height
            left, bottom, right, top = ds.bounds
            lon, lat = rasterio.warp.transform(
                ds.crs, "EPSG:4326", [(left + right) / 2], [(bottom + top) / 2]
            )
            crs = ds.crs
    except RasterioError as e:
        raise RasterError(f"expected a readable GeoTIFF at {file}, got: {e}") from e
    anchor = anchor_lonlat or (float(lon[0]), float(lat[0]))
    region = Region("ortho", *anchor)
    xb, yb = rasterio.warp.transform(
        crs, region.crs.to_wkt(), [left, right, right, left], [bottom, bottom, top, top]
    )
    x0, x1, y0, y1 = min(xb), max(xb), min(yb), max(yb)
    res = float(np.sqrt((x1 - x0) * (y1 - y0) / (width * height)))
    grid = Grid.covering((x0, y0, x1, y1), res)
    bands = [1, 1, 1] if count < 3 else [1, 2, 3]
    planes = [
        read_geotiff(file, grid, region, ResampleParams("bilinear", band=b))[::-1] for b in bands
    ]
    valid = np.all([np.isfinite(p) for p in planes], axis=0)
    if count == 4:
        alpha = read_geotiff(file, grid, region, ResampleParams("nearest", band=4))[::-1]
        valid &= np.nan_to_num(alpha) > 0
    stack = np.stack([np.nan_to_num(p) for p in planes], axis=-1)
    if stack.max() > 255.0:  # 16-bit imagery: stretch its 0.5-99.5 percentiles to 8 bits
        lo, hi = np.percentile(stack[valid], [0.5, 99.5]) if valid.any() else (0.0, 1.0)
        stack = (stack - lo) / max(hi - lo, 1e-9) * 255.0
    rgba = np.empty((*grid.shape, 4), dtype=np.uint8)
    rgba[..., :3] = np.clip(np.rint(stack), 0, 255).astype(np.uint8)
    rgba[..., 3] = np.where(valid, 255, 0).astype(np.uint8)
    _mask_white(rgba, params)
    gx0, gy0, gx1, gy1 = grid.bounds_m
    return Orthophoto(rgba, (gx0, gy0, gx1, gy1), res, str(file)), anchor


def _mask_white(rgba: Image8, params: OrthoParams) -> None:
    """Clear the alpha of pure-white areas that touch the image border (the mosaic's fill).

    Saturated white inside the photo (sunlit concrete, roofs) is real and is kept.
    """
    if not params.nodata_white:
        return
    white = np.all(rgba[..., :3] == 255, axis=-1).astype(np.uint8)
    n, lab = cv2.connectedComponents(white, connectivity=4)
    if n <= 1:
        return
    edge = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    edge = edge[edge > 0]
    rgba[np.isin(lab, edge), 3] = 0


def plan_from_layers(
    params: OrthoParams,
    region: Region,
    bounds_m: tuple[float, float, float, float],
    base_dirs: tuple[Path, ...] = (Path.cwd(),),
) -> CityPlan:
    """A :class:`~skyquery.sim.layout.CityPlan` from the GeoJSON layers (no roads).

    A spot belongs to the lot that contains its centroid (else it is a kerbside spot); its
    heading is along its longer side.
    """
    layers: dict[str, list[Polygon]] = {}
    for name in LAYER_NAMES:
        src = params.layers.get(name)
        if src is None:
            layers[name] = []
            continue
        geoms = load_geojson_local(resolve_path(src, base_dirs), region, params.layers_crs)
        layers[name] = [p for g in geoms for p in _polygons(g)]
    plan = CityPlan(bounds_m=bounds_m, pad_center_m=params.pad_xy_m)
    plan.lots = layers["lots"]
    plan.lot_kind = [params.lot_kind] * len(plan.lots)
    for s in layers["spots"]:
        c = s.centroid
        lot = next((i for i, g in enumerate(plan.lots) if g.contains(c)), -1)
        plan.spots.append(s)
        plan.spot_lot.append(lot)
        plan.spot_road.append(-1)
        plan.spot_heading_rad.append(_long_axis_rad(s))
    plan.cycle_lanes = layers["cycle_lanes"]
    plan.cycle_lane_road = [-1] * len(plan.cycle_lanes)
    plan.crosswalks = layers["crosswalks"]
    plan.crosswalk_road = [-1] * len(plan.crosswalks)
    plan.buildings = layers["buildings"]
    plan.building_tint = [1.0] * len(plan.buildings)
    plan.building_ridge_ns = [False] * len(plan.buildings)
    return plan


def _polygons(g: BaseGeometry) -> list[Polygon]:
    return [p for p in shapely.get_parts(g) if isinstance(p, Polygon) and not p.is_empty]


def _long_axis_rad(p: Polygon) -> float:
    rect = np.asarray(p.minimum_rotated_rectangle.exterior.coords)[:3]
    a, b = rect[1] - rect[0], rect[2] - rect[1]
    v = a if math.hypot(*a) >= math.hypot(*b) else b
    return float(math.atan2(v[1], v[0]))
