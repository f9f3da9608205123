"""GeoJSON of the dataframe types: which columns a map keeps, and the feature collection.

Private to :mod:`skyquery.engine.dataframes`; each type's ``to_geojson`` calls
:func:`feature_collection` with its geometries and :func:`map_columns` of its Arrow table.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import shapely

from skyquery.geo.crs import Region

#: The fixed columns each frame type's GeoJSON keeps as properties: what a map shows. The
#: ``extra`` columns of one value per row are kept too; lists (detection ids, paths, pixel
#: boxes) are left to the Parquet output, where they cost a tenth as much.
GEOJSON_COLUMNS: Mapping[str, tuple[str, ...]] = {
    "detections": ("id", "flight_id", "frame_idx", "t", "cls", "score", "model"),
    "sequences": ("id", "flight_id", "cls", "start_t", "end_t", "duration_s", "length",
                  "displacement_m"),
    "matrix": ("i", "j", "t", "value"),
}  # fmt: skip

#: Fixed columns of each type's Arrow table that GeoJSON leaves out.
_NOT_ON_MAP: Mapping[str, frozenset[str]] = {
    "detections": frozenset(
        ["xmin_m", "ymin_m", "xmax_m", "ymax_m", "xmin_px", "ymin_px", "xmax_px", "ymax_px"]
    ),
    "sequences": frozenset(["detection_ids", "path_m"]),
    "matrix": frozenset(["cell_id"]),
}


def map_columns(table: pa.Table, kind: str) -> pa.Table:
    """The columns of ``table`` that a GeoJSON map keeps: the fixed ones of ``kind`` and
    every other column of one scalar value per row."""
    keep = [
        c
        for c in table.column_names
        if c in GEOJSON_COLUMNS[kind]
        or (
            c not in _NOT_ON_MAP[kind]
            and not pa.types.is_nested(table.schema.field(c).type)
            and not pa.types.is_binary(table.schema.field(c).type)
        )
    ]
    return table.select(keep)


def feature_collection(
    geoms_m: npt.NDArray[np.object_], props: pa.Table, region: Region
) -> dict[str, Any]:
    """GeoJSON features with geometries turned from region metres to lon/lat."""
    if len(geoms_m):
        coords = shapely.get_coordinates(geoms_m)
        lon, lat = region.to_lonlat(coords[:, 0], coords[:, 1])
        geoms = shapely.set_coordinates(
            np.asarray(geoms_m, dtype=object).copy(), np.column_stack([lon, lat])
        )
        gj = [json.loads(g) for g in shapely.to_geojson(geoms)]
    else:
        gj = []
    rows = props.to_pylist()
    feats = [
        {"type": "Feature", "geometry": g, "properties": _json_props(r)}
        for g, r in zip(gj, rows, strict=True)
    ]
    return {"type": "FeatureCollection", "features": feats}


def _json_props(row: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in row.items():
        if isinstance(v, float) and not np.isfinite(v):
            out[k] = None
        elif isinstance(v, bytes):
            continue
        else:
            out[k] = v
    return out
