"""Import (→ M): a raster or vector layer rasterised onto the program's grid (static)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np

from skyquery.engine.context import BatchContext
from skyquery.engine.dataframes import Matrix
from skyquery.engine.ops._common import grid_for
from skyquery.engine.registry import Operator, operator, param
from skyquery.errors import ParamError
from skyquery.geo.raster import ResampleParams, geojson_mask, read_geotiff, read_png

#: File suffixes Import reads, by kind.
SUFFIXES: dict[str, tuple[str, ...]] = {
    "png": (".png", ".jpg", ".jpeg"),
    "geotiff": (".tif", ".tiff"),
    "geojson": (".geojson", ".json"),
}


@dataclass(frozen=True)
class ImportParams:
    """Which file, on which grid.

    Parameters
    ----------
    path : str
        A PNG (with a world file beside it, or ``xmin``..``ymax`` bounds), a GeoTIFF, or a
        GeoJSON file. Relative paths are relative to the program's folder.
    cell : float or None
        Cell side in metres (None: the project default, filled in by the planner).
    xmin, ymin, xmax, ymax : float or None
        A PNG's outer edges in region metres, instead of a world file.
    crs : str
        GeoJSON coordinates: ``''`` for WGS84 lon/lat (RFC 7946), ``'local'`` for region
        metres.
    base_dir : str
        The folder of the program that names the file (set by the planner).
    """

    path: Annotated[str, param("string", doc="a PNG (+ world file), GeoTIFF or GeoJSON file")]
    cell: Annotated[float | None, param("number", doc="cell side in metres (project default)")] = (
        None
    )
    xmin: Annotated[float | None, param("number", doc="PNG west edge, metres")] = None
    ymin: Annotated[float | None, param("number", doc="PNG south edge, metres")] = None
    xmax: Annotated[float | None, param("number", doc="PNG east edge, metres")] = None
    ymax: Annotated[float | None, param("number", doc="PNG north edge, metres")] = None
    crs: Annotated[str, param("string", doc="GeoJSON CRS: '' (lon/lat) or 'local'")] = ""
    base_dir: Annotated[str, param("string", dsl=False)] = ""

    def __post_init__(self) -> None:
        if not isinstance(self.path, str) or not self.path:
            raise ParamError(f"path must be a non-empty string, got {self.path!r}")
        if kind_of(self.path) is None:
            known = sorted(s for v in SUFFIXES.values() for s in v)
            raise ParamError(f"expected a file ending in one of {known}, got {self.path!r}")
        bounds = (self.xmin, self.ymin, self.xmax, self.ymax)
        if any(b is None for b in bounds) and any(b is not None for b in bounds):
            raise ParamError(f"give all four of xmin, ymin, xmax, ymax or none, got {bounds}")

    def resolved(self, fallback: Path) -> Path:
        """The file's path: absolute, or under ``base_dir`` (else ``fallback``)."""
        p = Path(self.path)
        if p.is_absolute():
            return p
        return (Path(self.base_dir) if self.base_dir else fallback) / p


def kind_of(path: str) -> str | None:
    """``'png'``, ``'geotiff'`` or ``'geojson'`` from the suffix, or None."""
    suffix = Path(path).suffix.lower()
    for kind, sfx in SUFFIXES.items():
        if suffix in sfx:
            return kind
    return None


@operator("Import")
class Import(Operator[ImportParams]):
    """Read a layer file onto the program's grid as a static matrix (one row per cell).

    PNG (and JPEG) images are masks: a cell is 1 where the image is at least half bright at
    the cell's centre, else 0, the same rule as for GeoJSON (an average over the cell would
    drop a layer narrower than half a cell, such as a 1.8 m cycle lane on 5 m cells); the
    image is placed by its world file (``.pgw``/``.pngw``/``.wld``) or by ``xmin``..``ymax``.
    GeoTIFFs keep their values (band 1, any CRS). GeoJSON polygons become
    a 0/1 mask (a cell is in when its centre is). Where the layer does not reach, 0.

    Example: ``crosswalks = Import('crosswalks.png')``.
    """

    inputs = ()
    output = Matrix
    params_type = ImportParams
    static_output = True

    def run(self, ctx: BatchContext, *_: Any) -> Matrix:
        """The layer on the grid of ``cell`` metres."""
        p = self.params
        if p.cell is None:
            raise ParamError("Import needs a cell size; the planner fills in the default")
        grid = grid_for(ctx, p.cell)
        path = p.resolved(ctx.base_dir)
        kind = kind_of(p.path)
        if kind == "png":
            bounds = None if p.xmin is None else (p.xmin, p.ymin, p.xmax, p.ymax)
            v = read_png(path, grid, bounds_m=bounds, params=ResampleParams("nearest"))  # type: ignore[arg-type]
            values = (np.nan_to_num(v, nan=0.0) >= 127.5).astype(np.float64)
        elif kind == "geotiff":
            values = np.nan_to_num(read_geotiff(path, grid, ctx.region), nan=0.0)
        else:
            crs = "local" if p.crs == "local" else None
            values = geojson_mask(path, grid, ctx.region, crs=crs).astype(np.float64)
        return Matrix.from_dense(grid, values)
