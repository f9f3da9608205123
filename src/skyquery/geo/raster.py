"""Raster and vector layers on a :class:`~skyquery.geo.grid.Grid`.

Two kinds of input become arrays of shape ``(n_rows, n_cols)`` in grid order
(row 0 = south, see :mod:`skyquery.geo.grid`):

* **Vector layers**: GeoJSON polygons and multipolygons become a boolean mask
  (a cell is in when its centre is inside, or with ``all_touched`` when the
  shape touches it at all; :func:`rasterize_mask`) or an exact covered fraction
  (:func:`rasterize_fraction`). Lines and points are buffered by
  ``line_width_m / 2`` first. GeoJSON is WGS84 lon/lat (RFC 7946) unless the
  file carries a legacy ``"crs"`` member or the caller names a CRS; ``"local"``
  means the coordinates are already region metres.
* **Raster layers**: a GeoTIFF in any CRS (:func:`read_geotiff`) or a PNG with a
  world file or explicit bounds (:func:`read_png`), resampled onto the grid
  with :func:`rasterio.warp.reproject`. Cells with no data are NaN.

rasterio works north-up (row 0 = north). This module rasterises and resamples
in that orientation with :func:`grid_transform` and flips once, with
:meth:`Grid.from_north_up`, before returning.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import rasterio
import rasterio.features
import rasterio.transform
import rasterio.warp
import shapely
import shapely.errors
import shapely.geometry
from affine import Affine
from PIL import Image, UnidentifiedImageError
from pyproj import CRS
from rasterio.crs import CRS as RioCRS  # noqa: N811
from rasterio.enums import Resampling
from rasterio.errors import RasterioError
from shapely.geometry.base import BaseGeometry

from skyquery.arrays import BoolArray, FloatArray
from skyquery.errors import GeoError, ParamError, RasterError
from skyquery.geo.crs import Region
from skyquery.geo.grid import Grid
from skyquery.geo.vector import (
    _LOCAL,
    GeoJSONSource,
    GeomArray,
    _as_crs,
    load_geojson_local,
)

#: Resampling names accepted by :class:`ResampleParams`.
RESAMPLING: dict[str, Resampling] = {
    "nearest": Resampling.nearest,
    "bilinear": Resampling.bilinear,
    "cubic": Resampling.cubic,
    "average": Resampling.average,
    "mode": Resampling.mode,
    "min": Resampling.min,
    "max": Resampling.max,
}

_WORLD_FILE_SUFFIXES = (".pgw", ".pngw", ".wld", ".PGW", ".PNGW", ".WLD")


# ---------------------------------------------------------------- parameters


@dataclass(frozen=True)
class RasterizeParams:
    """How vector shapes become grid cells.

    Parameters
    ----------
    line_width_m : float or None
        Width given to lines and points (buffered by half of it on each
        side). Required, ``> 0``, when the input holds lines or points.
    all_touched : bool
        Mask rule: ``False`` takes a cell when its centre is inside a shape;
        ``True`` takes every cell the shape touches.
    """

    line_width_m: float | None = None
    all_touched: bool = False

    def __post_init__(self) -> None:
        w = self.line_width_m
        if w is not None and not (
            isinstance(w, int | float) and not isinstance(w, bool) and math.isfinite(w) and w > 0
        ):
            raise ParamError(f"line_width_m must be a finite number > 0 or None, got {w!r}")
        if not isinstance(self.all_touched, bool):
            raise ParamError(f"all_touched must be a bool, got {self.all_touched!r}")


@dataclass(frozen=True)
class ResampleParams:
    """How a raster is resampled onto the grid.

    Parameters
    ----------
    resampling : str
        One of :data:`RESAMPLING`: ``"nearest"`` (or ``"mode"``) for masks and
        class labels, ``"bilinear"`` or ``"average"`` for continuous values.
    band : int
        1-based band (or PNG channel) to read.
    """

    resampling: str = "bilinear"
    band: int = 1

    def __post_init__(self) -> None:
        if self.resampling not in RESAMPLING:
            raise ParamError(
                f"resampling must be one of {sorted(RESAMPLING)}, got {self.resampling!r}"
            )
        if not (isinstance(self.band, int) and not isinstance(self.band, bool) and self.band >= 1):
            raise ParamError(f"band must be an integer >= 1 (1-based), got {self.band!r}")


# ------------------------------------------------------------- grid affine


def grid_transform(grid: Grid) -> Affine:
    """The north-up affine of ``grid`` (row 0 = north), as rasterio expects.

    Pixel ``(col, row)`` of a north-up array maps to local metres
    ``(x0 + col*cell, y_top - row*cell)``, where ``y_top`` is the grid's
    northern edge. Grid row ``i`` is north-up row ``n_rows - 1 - i``.
    """
    xmin, _, _, ymax = grid.bounds_m
    return Affine(grid.cell_m, 0.0, xmin, 0.0, -grid.cell_m, ymax)


def rasterize_mask(
    geoms_local: Sequence[BaseGeometry] | GeomArray,
    grid: Grid,
    params: RasterizeParams | None = None,
) -> BoolArray:
    """Boolean ``(n_rows, n_cols)`` mask of the cells the shapes cover.

    Uses :func:`rasterio.features.rasterize` on the grid's north-up affine. A
    cell is in when its centre is inside a shape, or with
    ``params.all_touched`` when the shape touches it.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> g = Grid((0.0, 0.0), 10.0, (3, 3))
    >>> rasterize_mask([box(10, 0, 20, 30)], g)[:, 1].tolist()
    [True, True, True]
    """
    p = params or RasterizeParams()
    shapes = _areal(geoms_local, p)
    if len(shapes) == 0:
        return np.zeros(grid.shape, dtype=np.bool_)
    burned = rasterio.features.rasterize(
        ((g, 1) for g in shapes),
        out_shape=grid.shape,
        transform=grid_transform(grid),
        fill=0,
        all_touched=p.all_touched,
        dtype="uint8",
    )
    return np.asarray(grid.from_north_up(burned) > 0, dtype=np.bool_)


def rasterize_fraction(
    geoms_local: Sequence[BaseGeometry] | GeomArray,
    grid: Grid,
    params: RasterizeParams | None = None,
) -> FloatArray:
    """Exact fraction in ``[0, 1]`` of each cell's area that the shapes cover.

    Overlapping shapes are merged first, so no cell counts an area twice.
    """
    p = params or RasterizeParams()
    shapes = _areal(geoms_local, p)
    frac = np.zeros(grid.n_cells, dtype=np.float64)
    if len(shapes) == 0:
        return frac.reshape(grid.shape)
    parts = shapely.get_parts(shapely.union_all(shapes))
    all_ids = np.arange(grid.n_cells, dtype=np.int64)
    # Only cells whose box meets a part are intersected; the STR-tree finds them.
    boxes = grid.cell_polygons(all_ids)
    tree = shapely.STRtree(boxes)
    part_idx, box_idx = tree.query(parts, predicate="intersects")
    area = shapely.area(shapely.intersection(boxes[box_idx], parts[part_idx]))
    np.add.at(frac, box_idx, area)
    return np.minimum(frac / grid.cell_area_m2, 1.0).reshape(grid.shape)


def geojson_mask(
    source: GeoJSONSource,
    grid: Grid,
    region: Region | None,
    *,
    crs: str | CRS | None = None,
    params: RasterizeParams | None = None,
) -> BoolArray:
    """Boolean mask on ``grid`` of a GeoJSON layer (see :func:`load_geojson_local`).

    Examples
    --------
    >>> g = Grid((0.0, 0.0), 10.0, (2, 2))
    >>> line = {"type": "LineString", "coordinates": [[0, 5], [20, 5]]}
    >>> geojson_mask(line, g, None, crs="local",
    ...              params=RasterizeParams(line_width_m=2.0)).astype(int).tolist()
    [[1, 1], [0, 0]]
    """
    return rasterize_mask(load_geojson_local(source, region, crs), grid, params)


def geojson_fraction(
    source: GeoJSONSource,
    grid: Grid,
    region: Region | None,
    *,
    crs: str | CRS | None = None,
    params: RasterizeParams | None = None,
) -> FloatArray:
    """Covered fraction on ``grid`` of a GeoJSON layer (see :func:`load_geojson_local`)."""
    return rasterize_fraction(load_geojson_local(source, region, crs), grid, params)


# ------------------------------------------------------------------ rasters


def read_geotiff(
    path: str | Path,
    grid: Grid,
    region: Region,
    params: ResampleParams | None = None,
) -> FloatArray:
    """One band of a georeferenced raster (any CRS), resampled onto ``grid``.

    Parameters
    ----------
    path : path
        A GeoTIFF (or any raster GDAL opens) with a CRS and geotransform.
    grid : Grid
        The target grid, in ``region``'s local frame.
    region : Region
        Supplies the local CRS (``region.crs``).
    params : ResampleParams
        Resampling and band.

    Returns
    -------
    float64 array ``(n_rows, n_cols)`` in grid order; NaN where the raster has
    no data or does not reach.
    """
    p = params or ResampleParams()
    file = _existing_file(path, "raster")
    try:
        with rasterio.open(file) as ds:
            if ds.crs is None:
                raise RasterError(
                    f"expected a georeferenced raster with a CRS in {file}, found none"
                )
            if p.band > ds.count:
                raise RasterError(f"expected band {p.band} in {file}, found {ds.count} band(s)")
            src = ds.read(p.band).astype(np.float64)
            src_transform, src_crs, nodata = ds.transform, ds.crs, ds.nodata
    except RasterioError as e:
        raise RasterError(f"expected a readable raster at {file}, got: {e}") from e
    if nodata is not None:
        src[src == nodata] = np.nan
    return _resample(
        src, src_transform, src_crs, grid, RioCRS.from_wkt(region.crs.to_wkt()), p, file
    )


def read_world_file(path: str | Path) -> Affine:
    """Affine of a world file (six lines ``A D B E C F``), for pixel *corners*.

    The world file gives the centre of the upper-left pixel ``(C, F)``; the
    returned affine maps pixel-corner coordinates, as rasterio uses, so its
    offset is shifted by half a pixel.
    """
    file = _existing_file(path, "world file")
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise RasterError(f"expected a readable text world file at {file}, got: {e}") from e
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    try:
        vals = [float(v) for v in lines]
    except ValueError:
        vals = []
    if len(vals) != 6 or not all(math.isfinite(v) for v in vals):
        raise RasterError(
            f"expected six numbers (A D B E C F, one a line) in world file {file}, "
            f"found {len(lines)} line(s): {lines[:7]!r}"
        )
    a, d, b, e_, c, f = vals
    if a * e_ - b * d == 0.0:
        raise RasterError(f"expected a non-degenerate pixel size in world file {file}, got {vals}")
    return Affine(a, b, c - 0.5 * a - 0.5 * b, d, e_, f - 0.5 * d - 0.5 * e_)


def find_world_file(path: str | Path) -> Path | None:
    """The world file beside an image (``.pgw``, ``.pngw`` or ``.wld``), or None."""
    p = Path(path)
    for suffix in _WORLD_FILE_SUFFIXES:
        cand = p.with_suffix(suffix)
        if cand.is_file():
            return cand
    return None


def read_png(
    path: str | Path,
    grid: Grid,
    *,
    bounds_m: tuple[float, float, float, float] | None = None,
    region: Region | None = None,
    crs: str | CRS = _LOCAL,
    params: ResampleParams | None = None,
) -> FloatArray:
    """One channel of a PNG (or any image Pillow reads), resampled onto ``grid``.

    The image is placed by ``bounds_m`` = ``(xmin, ymin, xmax, ymax)`` of its
    outer edges when given, else by its world file (``.pgw``/``.pngw``/``.wld``
    beside it).

    Parameters
    ----------
    path : path
        The image.
    grid : Grid
        Target grid.
    bounds_m : (xmin, ymin, xmax, ymax), optional
        The image's extent in local metres; overrides any world file.
    region : Region, optional
        Needed only when ``crs`` is not ``"local"``.
    crs : ``"local"`` or a CRS
        The CRS of the world file's coordinates. ``"local"`` (default) means
        region metres; ``bounds_m`` are always region metres.
    params : ResampleParams
        Resampling and channel (1-based: 1 = grey or red, 2 = green, ...).

    Returns
    -------
    float64 array ``(n_rows, n_cols)`` in grid order; NaN where the image does
    not reach.
    """
    p = params or ResampleParams()
    file = _existing_file(path, "image")
    try:
        with Image.open(file) as im:
            im.load()
            arr = np.asarray(im)
    except (UnidentifiedImageError, OSError) as e:
        raise RasterError(f"expected a readable image at {file}, got: {e}") from e
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if p.band > arr.shape[2]:
        raise RasterError(f"expected channel {p.band} in {file}, found {arr.shape[2]} channel(s)")
    src = arr[:, :, p.band - 1].astype(np.float64)
    height, width = src.shape

    if bounds_m is not None:
        try:
            xmin, ymin, xmax, ymax = (float(v) for v in bounds_m)
        except (TypeError, ValueError) as e:
            raise ParamError(f"bounds_m must be four numbers, got {bounds_m!r}") from e
        if not (xmax > xmin and ymax > ymin):
            raise ParamError(f"bounds_m must have xmax > xmin and ymax > ymin, got {bounds_m!r}")
        # Built by hand: rasterio's from_bounds uses Affine's deprecated ``*`` product.
        transform = Affine((xmax - xmin) / width, 0.0, xmin, 0.0, -(ymax - ymin) / height, ymax)
        src_is_local = True
    else:
        world = find_world_file(file)
        if world is None:
            raise RasterError(
                f"expected a world file (.pgw, .pngw or .wld) beside {file} or bounds_m, "
                "found neither"
            )
        transform = read_world_file(world)
        src_is_local = isinstance(crs, str) and crs == _LOCAL

    if src_is_local:
        # Source and target are one frame; any projected CRS makes the warp an identity.
        frame = (region or Region("local", 0.0, 0.0)).crs
        rio = RioCRS.from_wkt(frame.to_wkt())
        return _resample(src, transform, rio, grid, rio, p, file)
    if region is None:
        raise GeoError(f"a Region is needed to place {file} given in CRS {crs!r}, got None")
    src_crs = RioCRS.from_wkt(_as_crs(crs).to_wkt())
    return _resample(src, transform, src_crs, grid, RioCRS.from_wkt(region.crs.to_wkt()), p, file)


def threshold_mask(values: npt.ArrayLike, threshold: float, *, above: bool = True) -> BoolArray:
    """``values >= threshold`` (or ``<=`` with ``above=False``); NaN is never in the mask."""
    v = np.asarray(values, dtype=np.float64)
    if not math.isfinite(threshold):
        raise ParamError(f"threshold must be finite, got {threshold!r}")
    with np.errstate(invalid="ignore"):
        out = v >= threshold if above else v <= threshold
    return np.asarray(out & ~np.isnan(v), dtype=np.bool_)


# ------------------------------------------------------------------ private


def _resample(
    src: FloatArray,
    src_transform: Affine,
    src_crs: RioCRS,
    grid: Grid,
    dst_crs: RioCRS,
    p: ResampleParams,
    file: Path,
) -> FloatArray:
    height, width = src.shape
    dst_transform = grid_transform(grid)
    left, bottom, right, top = rasterio.transform.array_bounds(height, width, src_transform)
    try:
        xmin, ymin, xmax, ymax = rasterio.warp.transform_bounds(
            src_crs, dst_crs, left, bottom, right, top, densify_pts=21
        )
    except RasterioError as e:
        raise RasterError(f"cannot project the extent of {file} into the region frame: {e}") from e
    gxmin, gymin, gxmax, gymax = grid.bounds_m
    if xmax <= gxmin or xmin >= gxmax or ymax <= gymin or ymin >= gymax:
        raise RasterError(
            f"expected {file} to overlap the grid {tuple(round(v, 3) for v in grid.bounds_m)}, "
            f"but it covers {tuple(round(v, 3) for v in (xmin, ymin, xmax, ymax))} in local metres"
        )
    dst = np.full(grid.shape, np.nan, dtype=np.float64)
    rasterio.warp.reproject(
        source=src,
        destination=dst,
        src_transform=src_transform,
        src_crs=src_crs,
        src_nodata=np.nan,
        dst_transform=dst_transform,
        dst_crs=dst_crs,
        dst_nodata=np.nan,
        resampling=RESAMPLING[p.resampling],
    )
    return np.asarray(grid.from_north_up(dst), dtype=np.float64)


def _existing_file(path: str | Path, what: str) -> Path:
    file = Path(path)
    if not file.is_file():
        raise RasterError(f"expected a {what} file at {file}, found nothing there")
    return file


def _areal(geoms: Sequence[BaseGeometry] | GeomArray, p: RasterizeParams) -> GeomArray:
    """Polygon parts only: lines and points buffered by half the line width; empties dropped."""
    arr = np.empty(len(geoms), dtype=object)
    arr[:] = list(geoms)
    if arr.size == 0:
        return arr
    bad = [k for k, g in enumerate(arr) if not isinstance(g, BaseGeometry)]
    if bad:
        raise GeoError(f"expected shapely geometries, got {type(arr[bad[0]]).__name__} at {bad[0]}")
    parts = np.asarray(shapely.get_parts(arr), dtype=object)
    parts = parts[~shapely.is_empty(parts)]
    thin = shapely.get_dimensions(parts) < 2
    if np.any(thin):
        if p.line_width_m is None:
            kind = parts[thin][0].geom_type
            raise ParamError(
                f"line_width_m is needed to rasterise lines and points, got None for a {kind}"
            )
        parts[thin] = shapely.buffer(parts[thin], 0.5 * p.line_width_m)
    return parts
