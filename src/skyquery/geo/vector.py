"""GeoJSON layers: read features and bring them into a region's local frame.

GeoJSON is WGS84 lon/lat (RFC 7946) unless the file carries a legacy ``"crs"``
member or the caller names a CRS; ``"local"`` means the coordinates are
already region metres. Rasterising the shapes onto a grid lives in
:mod:`skyquery.geo.raster`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import shapely.errors
import shapely.geometry
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError
from shapely.geometry.base import BaseGeometry

from skyquery.arrays import FloatArray
from skyquery.arrays import ObjectArray as GeomArray
from skyquery.errors import GeoError, RasterError
from skyquery.geo.crs import Region

GeoJSONSource = str | Path | Mapping[str, Any]

_GEOMETRY_TYPES = frozenset(
    {
        "Point",
        "MultiPoint",
        "LineString",
        "MultiLineString",
        "Polygon",
        "MultiPolygon",
        "GeometryCollection",
    }
)
_LOCAL = "local"


def read_geojson(source: GeoJSONSource) -> tuple[GeomArray, CRS | None]:
    """Shapely geometries of a GeoJSON FeatureCollection, Feature or Geometry.

    Parameters
    ----------
    source : path or mapping
        A ``.geojson`` file path, or the already-parsed object.

    Returns
    -------
    geometries : object array of shapely geometries
        In the file's coordinates (features with a null geometry are dropped).
    crs : pyproj.CRS or None
        The legacy ``"crs"`` member if the file has one (RFC 7946 drops it; some
        tools still write it), else ``None``.
    """
    obj, where = _load_geojson_obj(source)
    kind = obj.get("type") if isinstance(obj, Mapping) else None
    if kind == "FeatureCollection":
        feats = obj.get("features")
        if not isinstance(feats, list):
            raise RasterError(f"expected a 'features' list in the FeatureCollection{where}")
        geoms = [_feature_geometry(f, k, where) for k, f in enumerate(feats)]
    elif kind == "Feature":
        geoms = [_feature_geometry(obj, 0, where)]
    elif kind in _GEOMETRY_TYPES:
        geoms = [obj]
    else:
        found = f"type {kind!r}" if isinstance(obj, Mapping) else type(obj).__name__
        raise RasterError(
            f"expected a GeoJSON FeatureCollection, Feature or Geometry{where}, got {found}"
        )
    shapes = []
    for k, g in enumerate(geoms):
        if g is None:
            continue
        try:
            shapes.append(shapely.geometry.shape(g))
        except (KeyError, TypeError, ValueError, IndexError, shapely.errors.GEOSException) as e:
            raise RasterError(f"geometry {k}{where} is not valid GeoJSON: {e}") from e
    crs = _geojson_crs(obj, where)
    arr = np.empty(len(shapes), dtype=object)
    arr[:] = shapes
    return arr, crs


def geometries_to_local(
    geoms: Sequence[BaseGeometry] | GeomArray,
    region: Region | None,
    crs: str | CRS | None = None,
) -> GeomArray:
    """Project geometries into ``region``'s local frame.

    Parameters
    ----------
    geoms : shapely geometries
    region : Region or None
        The target frame; may be ``None`` only when ``crs == "local"``.
    crs : ``"local"``, a CRS (anything pyproj reads), or None
        The geometries' CRS. ``None`` means WGS84 lon/lat (RFC 7946);
        ``"local"`` means they are already in region metres (returned as is).
    """
    arr = np.empty(len(geoms), dtype=object)
    arr[:] = list(geoms)
    arr = np.asarray(shapely.force_2d(arr), dtype=object)
    if isinstance(crs, str) and crs == _LOCAL:
        return arr
    if region is None:
        raise GeoError(
            "a Region is needed to project lon/lat or CRS coordinates to local metres, got None"
        )
    if crs is None:

        def fn(xy: FloatArray) -> FloatArray:
            x, y = region.to_local(xy[:, 0], xy[:, 1])
            return np.column_stack([x, y])

    else:
        src = _as_crs(crs)
        tr = Transformer.from_crs(src, region.crs, always_xy=True)

        def fn(xy: FloatArray) -> FloatArray:
            x, y = tr.transform(xy[:, 0], xy[:, 1])
            return np.column_stack([np.asarray(x), np.asarray(y)])

    return np.asarray(shapely.transform(arr, fn), dtype=object)


def load_geojson_local(
    source: GeoJSONSource, region: Region | None, crs: str | CRS | None = None
) -> GeomArray:
    """:func:`read_geojson` then :func:`geometries_to_local`.

    The CRS is ``crs`` when given, else the file's ``"crs"`` member, else WGS84.
    """
    geoms, file_crs = read_geojson(source)
    return geometries_to_local(geoms, region, crs if crs is not None else file_crs)


def _load_geojson_obj(source: GeoJSONSource) -> tuple[Any, str]:
    if not isinstance(source, str | Path):
        return source, ""
    file = Path(source)
    if not file.is_file():
        raise RasterError(f"expected a GeoJSON file at {file}, found nothing there")
    try:
        return json.loads(file.read_text(encoding="utf-8")), f" in {file}"
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise RasterError(f"expected JSON in GeoJSON file {file}, got: {e}") from e


def _feature_geometry(f: Any, k: int, where: str) -> Any:
    if not (isinstance(f, Mapping) and f.get("type") == "Feature"):
        raise RasterError(f"expected feature {k}{where} to be a GeoJSON Feature, got {f!r:.80}")
    return f.get("geometry")


def _geojson_crs(obj: Mapping[str, Any], where: str) -> CRS | None:
    member = obj.get("crs")
    if member is None:
        return None
    name = member.get("properties", {}).get("name") if isinstance(member, Mapping) else None
    if not isinstance(name, str):
        raise RasterError(f"expected a named 'crs' member{where}, got {member!r}")
    try:
        return CRS.from_user_input(name)
    except CRSError as e:
        raise RasterError(f"unknown CRS {name!r}{where}: {e}") from e


def _as_crs(crs: str | CRS) -> CRS:
    try:
        return CRS.from_user_input(crs)
    except CRSError as e:
        raise GeoError(f"expected a CRS pyproj understands, got {crs!r}: {e}") from e
