"""A reference orthophoto on disk: any GeoTIFF placed in a region's local frame, and back.

:func:`load_reference` reads any raster that rasterio opens with a CRS and a geotransform
(an OpenDroneMap ``odm_orthophoto.tif``, an aerial or satellite GeoTIFF; UTM, Web Mercator,
lon/lat, ...) and reprojects it once onto a north-up grid of the region's local frame at
its own resolution (or a chosen one): the footprint's area divided by the pixel count.
1 band is read as gray, 3 or 4 as RGB (4: band 4 is alpha); 16-bit imagery is stretched
to 8 bits between its 0.5 and 99.5 percentiles. Cells outside the raster or with its
nodata value are marked invalid, so SIFT never sees the fill.

:func:`write_reference_geotiff` writes an image held in the local frame as a GeoTIFF in
another CRS (e.g. UTM): how a simulated world's orthoimage becomes a reference that
exercises the same reprojection path as a real one. :func:`file_sha256` names a reference
file by its content (the store caches features by it).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import rasterio
import rasterio.enums
import rasterio.warp
from affine import Affine
from rasterio.crs import CRS as RioCRS  # noqa: N811
from rasterio.enums import Resampling
from rasterio.errors import RasterioError

from skyquery.arrays import FloatArray, Image
from skyquery.errors import RasterError
from skyquery.geo.crs import Region

#: Largest reference accepted, in pixels of the local grid (a 2 km square at 0.2 m/px).
MAX_PIXELS = 100_000_000
#: Largest side of a reference in the local frame (metres): beyond it the local frame's
#: distortion is no longer negligible, so the reference is not the region's.
MAX_SIDE_M = 20_000.0


@dataclass(frozen=True, eq=False)
class ReferenceImage:
    """A reference orthophoto placed north-up in a region's local frame.

    Parameters
    ----------
    gray : (H, W) uint8
        Gray levels; row 0 is north.
    valid : (H, W) bool
        Where the raster has data.
    bounds_m : (x_min, y_min, x_max, y_max)
        Outer edges of the image in local metres.
    resolution_m : float
        Metres per pixel.
    source : str
        The file it came from.
    sha256 : str
        The file's content hash (:func:`file_sha256`).
    """

    gray: Image
    valid: npt.NDArray[np.bool_]
    bounds_m: tuple[float, float, float, float]
    resolution_m: float
    source: str
    sha256: str

    def px_to_local(self, uv_px: npt.ArrayLike) -> FloatArray:
        """Continuous pixels (``(0, 0)``: the top-left corner) to local metres (N, 2)."""
        uv = np.atleast_2d(np.asarray(uv_px, dtype=np.float64))
        x0, _, _, y1 = self.bounds_m
        r = self.resolution_m
        return np.column_stack([x0 + uv[:, 0] * r, y1 - uv[:, 1] * r])

    def H_world_to_px(self) -> FloatArray:
        """Homography from local metres to continuous pixels."""
        x0, _, _, y1 = self.bounds_m
        r = self.resolution_m
        return np.array([[1.0 / r, 0.0, -x0 / r], [0.0, -1.0 / r, y1 / r], [0.0, 0.0, 1.0]])


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def load_reference(
    path: str | Path, region: Region, resolution_m: float | None = None
) -> ReferenceImage:
    """Read a georeferenced raster and place it in ``region``'s local frame.

    Raises :class:`~skyquery.errors.RasterError` when the file is missing, unreadable,
    has no CRS, does not project into the region's frame, or is too large to be a
    region's reference.
    """
    file = Path(path)
    if not file.is_file():
        raise RasterError(f"expected a reference GeoTIFF at {file}, found nothing there")
    if resolution_m is not None and not (math.isfinite(resolution_m) and resolution_m > 0):
        raise RasterError(f"expected a reference resolution > 0 m/px, got {resolution_m!r}")
    dst_crs = RioCRS.from_wkt(region.crs.to_wkt())
    try:
        with rasterio.open(file) as ds:
            if ds.crs is None:
                raise RasterError(
                    f"expected a georeferenced GeoTIFF with a CRS in {file}, found none"
                )
            src = ds.read().astype(np.float64)
            transform, crs, nodata = ds.transform, ds.crs, ds.nodata
            width, height = ds.width, ds.height
            left, bottom, right, top = ds.bounds
        with np.errstate(all="ignore"):
            x0, y0, x1, y1 = rasterio.warp.transform_bounds(
                crs, dst_crs, left, bottom, right, top, densify_pts=21
            )
    except RasterioError as e:
        raise RasterError(f"expected a readable GeoTIFF at {file}, got: {e}") from e
    if not all(math.isfinite(v) for v in (x0, y0, x1, y1)) or max(x1 - x0, y1 - y0) > MAX_SIDE_M:
        raise RasterError(
            f"expected a reference within {MAX_SIDE_M / 1000:g} km of region {region.name!r} "
            f"(anchor {region.anchor_lon:.5f}, {region.anchor_lat:.5f}), but {file} does not "
            "project into its local frame there"
        )
    res = resolution_m or _own_resolution_m(
        crs, dst_crs, (left, bottom, right, top), width * height
    )
    cols, rows = math.ceil((x1 - x0) / res), math.ceil((y1 - y0) / res)
    if cols * rows > MAX_PIXELS:
        raise RasterError(
            f"expected a reference of at most {MAX_PIXELS} pixels, got {cols} x {rows} "
            f"at {res:.3g} m/px from {file} (pass a coarser resolution)"
        )
    if nodata is not None:
        src[src == nodata] = np.nan
    n_bands = src.shape[0]
    dst = np.full((n_bands, rows, cols), np.nan)
    rasterio.warp.reproject(
        source=src,
        destination=dst,
        src_transform=transform,
        src_crs=crs,
        src_nodata=np.nan,
        dst_transform=Affine(res, 0.0, x0, 0.0, -res, y1),
        dst_crs=dst_crs,
        dst_nodata=np.nan,
        resampling=Resampling.bilinear,
    )
    valid = np.all(np.isfinite(dst), axis=0)
    if n_bands == 4:
        valid &= np.nan_to_num(dst[3]) > 0
    rgb = n_bands >= 3
    plane = np.nan_to_num(0.299 * dst[0] + 0.587 * dst[1] + 0.114 * dst[2] if rgb else dst[0])
    if valid.any() and plane[valid].max() > 255.0:
        lo, hi = np.percentile(plane[valid], [0.5, 99.5])
        plane = (plane - lo) / max(hi - lo, 1e-9) * 255.0
    gray = np.where(valid, np.clip(np.rint(plane), 0, 255), 0).astype(np.uint8)
    bounds = (x0, y1 - rows * res, x0 + cols * res, y1)
    return ReferenceImage(gray, valid, bounds, res, str(file), file_sha256(file))


def _own_resolution_m(
    src_crs: RioCRS, dst_crs: RioCRS, bounds: tuple[float, float, float, float], n_px: int
) -> float:
    """The raster's pixel size in the local frame: its footprint's area over its pixels.

    The footprint is the projected quadrilateral of its corners, not its bounding box
    (which grows with the rotation between the two grids).
    """
    left, bottom, right, top = bounds
    with np.errstate(all="ignore"):
        x, y = rasterio.warp.transform(
            src_crs, dst_crs, [left, right, right, left], [bottom, bottom, top, top]
        )
    xa, ya = np.asarray(x), np.asarray(y)
    area = 0.5 * abs(float(np.dot(xa, np.roll(ya, -1)) - np.dot(ya, np.roll(xa, -1))))
    return math.sqrt(area / n_px)


def write_reference_geotiff(
    path: str | Path,
    image: Image,
    H_world_to_px: FloatArray,
    region: Region,
    crs: str,
    resolution_m: float,
) -> Path:
    """Write a north-up image of the local frame as an RGBA GeoTIFF in ``crs``.

    ``H_world_to_px`` maps local metres to the image's continuous pixels (a north-up
    scaling and shift, as :func:`skyquery.align.ortho.orthoimage` returns). The image is
    reprojected (bilinear) to ``crs`` at ``resolution_m``; band 4 is alpha.
    """
    H = np.asarray(H_world_to_px, dtype=np.float64)
    Hinv = np.linalg.inv(H)
    Hinv = Hinv / Hinv[2, 2]
    src_tf = Affine(Hinv[0, 0], Hinv[0, 1], Hinv[0, 2], Hinv[1, 0], Hinv[1, 1], Hinv[1, 2])
    img = np.asarray(image, dtype=np.uint8)
    bands = np.repeat(img[None], 3, axis=0) if img.ndim == 2 else np.moveaxis(img[..., :3], 2, 0)
    src = np.concatenate([bands, np.full((1, *img.shape[:2]), 255, np.uint8)])
    src_crs = RioCRS.from_wkt(region.crs.to_wkt())
    dst_crs = RioCRS.from_user_input(crs)
    h, w = img.shape[:2]
    # North-up (``H`` is a scaling and a shift): the corners are the bounds. The target
    # grid is built here: rasterio's from_bounds uses Affine's deprecated ``*`` product.
    xs = (src_tf.c, src_tf.c + src_tf.a * w)
    ys = (src_tf.f, src_tf.f + src_tf.e * h)
    left, bottom, right, top = rasterio.warp.transform_bounds(
        src_crs, dst_crs, min(xs), min(ys), max(xs), max(ys), densify_pts=21
    )
    width = math.ceil((right - left) / resolution_m)
    height = math.ceil((top - bottom) / resolution_m)
    tf = Affine(resolution_m, 0.0, left, 0.0, -resolution_m, top)
    dst = np.zeros((4, height, width), dtype=np.uint8)
    rasterio.warp.reproject(
        source=src,
        destination=dst,
        src_transform=src_tf,
        src_crs=src_crs,
        dst_transform=tf,
        dst_crs=dst_crs,
        resampling=Resampling.bilinear,
    )
    out = Path(path)
    profile = {
        "driver": "GTiff",
        "width": width,
        "height": height,
        "count": 4,
        "dtype": "uint8",
        "crs": dst_crs,
        "transform": tf,
        "compress": "deflate",
        "photometric": "RGB",
    }
    with rasterio.open(out, "w", **profile) as ds:
        ds.write(dst)
        ds.colorinterp = [
            rasterio.enums.ColorInterp.red,
            rasterio.enums.ColorInterp.green,
            rasterio.enums.ColorInterp.blue,
            rasterio.enums.ColorInterp.alpha,
        ]
    return out
