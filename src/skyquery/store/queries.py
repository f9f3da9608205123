"""Read queries over the store's row tables, for the layers above it (the engine's run context).

The SQL on ``detections`` and ``frames`` lives here, beside the schema in
:mod:`skyquery.store.catalog`, so that no module outside ``store/`` names a
table or a column of the store. Every function reads on its own cursor
(:meth:`Catalog.query`) and returns Arrow columns, never rows.
"""

from __future__ import annotations

import pyarrow as pa

from skyquery.errors import ParamError
from skyquery.store.catalog import ROW_TABLES, Catalog

__all__ = [
    "DETECTION_COLUMNS",
    "count_rows",
    "detection_models",
    "frame_footprints",
    "has_detections",
    "model_detections",
]

#: The columns :func:`model_detections` returns, in order.
DETECTION_COLUMNS: tuple[str, ...] = ("id", "flight_id", "frame_idx", "t", "cls", "score",
                                      "xmin_m", "ymin_m", "xmax_m", "ymax_m", "xmin_px",
                                      "ymin_px", "xmax_px", "ymax_px", "model")  # fmt: skip

#: The tables :func:`count_rows` counts.
COUNTED_TABLES: tuple[str, ...] = ("regions", "flights", *ROW_TABLES)


def detection_models(catalog: Catalog) -> list[str]:
    """The names of the models with detections in the store, sorted."""
    rows = catalog.query(
        "SELECT DISTINCT model FROM detections WHERE model IS NOT NULL ORDER BY model"
    )
    return [str(m) for m in rows["model"].to_pylist()]


def has_detections(catalog: Catalog, model: str) -> bool:
    """Whether the store holds at least one detection of ``model``."""
    rows = catalog.query("SELECT 1 FROM detections WHERE model = ? LIMIT 1", [model])
    return rows.num_rows > 0


def model_detections(catalog: Catalog, model: str, flight_id: str) -> pa.Table:
    """The detections of ``model`` in one flight, by frame then id (:data:`DETECTION_COLUMNS`).

    A flight or model with no rows gives an empty table with the same columns.
    """
    cols = ", ".join(DETECTION_COLUMNS)
    return catalog.query(
        f"SELECT {cols} FROM detections WHERE model = ? AND flight_id = ? ORDER BY frame_idx, id",
        [model, flight_id],
    )


def frame_footprints(catalog: Catalog, flight_id: str) -> pa.Table:
    """``flight_id, frame_idx, t, footprint_wkb`` of a flight's frames that have a footprint,
    by frame (empty when none has)."""
    return catalog.query(
        "SELECT flight_id, frame_idx, t, footprint_wkb FROM frames "
        "WHERE flight_id = ? AND footprint_wkb IS NOT NULL ORDER BY frame_idx",
        [flight_id],
    )


def count_rows(catalog: Catalog, table: str) -> int:
    """The number of rows in one of the store's tables (:data:`COUNTED_TABLES`).

    Raises
    ------
    ParamError
        ``table`` is not one of them.
    """
    if table not in COUNTED_TABLES:
        raise ParamError(f"expected a store table ({', '.join(COUNTED_TABLES)}), got {table!r}")
    rows = catalog.query(f"SELECT count(*) AS n FROM {table}")
    return int(rows.column("n")[0].as_py())
