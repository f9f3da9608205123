"""Global groups in the store: the landmarks that frame alignment learns, per region.

Table ``global_groups``: region, gid, x_m, y_m, h_m, count, descriptor (128 float32 as a BLOB).
A region's groups are replaced as a whole on :func:`save_groups` (inside one transaction),
so later flights over the same region align against what earlier flights saw.
"""

from __future__ import annotations

from typing import Any

import duckdb
import numpy as np
import pyarrow as pa

from skyquery.store.catalog import Catalog

_SCHEMA = """
CREATE TABLE IF NOT EXISTS global_groups (
    region VARCHAR NOT NULL, gid BIGINT NOT NULL, x_m DOUBLE NOT NULL, y_m DOUBLE NOT NULL,
    h_m DOUBLE NOT NULL, count BIGINT NOT NULL, descriptor BLOB NOT NULL);
"""


def save_groups(
    cat: Catalog, region: str, cols: dict[str, Any], *, cur: duckdb.DuckDBPyConnection | None = None
) -> int:
    """Replace ``region``'s global groups with ``cols`` (``GlobalGroups.to_columns()``);
    inside the caller's transaction ``cur`` when given."""
    desc = np.ascontiguousarray(cols["desc"], dtype=np.float32)
    n = len(cols["gid"])
    tbl = pa.table(
        {
            "gid": pa.array(np.asarray(cols["gid"], dtype=np.int64)),
            "x_m": pa.array(np.asarray(cols["x_m"], dtype=np.float64)),
            "y_m": pa.array(np.asarray(cols["y_m"], dtype=np.float64)),
            "h_m": pa.array(np.asarray(cols["h_m"], dtype=np.float64)),
            "count": pa.array(np.asarray(cols["count"], dtype=np.int64)),
            "descriptor": pa.array([desc[i].tobytes() for i in range(n)], type=pa.binary()),
        }
    )
    with cat.transaction(cur) as cur:
        cur.execute(_SCHEMA)
        cur.execute("DELETE FROM global_groups WHERE region = ?", [region])
        cur.register("_groups_in", tbl)
        cur.execute(
            "INSERT INTO global_groups "
            "SELECT ?, gid, x_m, y_m, h_m, count, descriptor FROM _groups_in",
            [region],
        )
        cur.unregister("_groups_in")
    return n


def load_groups(cat: Catalog, region: str) -> dict[str, Any] | None:
    """``region``'s global groups as columns, or None when it has none."""
    with cat.transaction() as cur:
        cur.execute(_SCHEMA)
    tbl = cat.query(
        "SELECT gid, x_m, y_m, h_m, count, descriptor FROM global_groups WHERE region = ? "
        "ORDER BY gid",
        [region],
    )
    if tbl.num_rows == 0:
        return None
    blobs = tbl["descriptor"].to_pylist()
    desc = np.frombuffer(b"".join(blobs), dtype=np.float32).reshape(len(blobs), 128)
    out: dict[str, Any] = {
        name: np.asarray(
            tbl[name].to_numpy(), dtype=np.float64 if name.endswith("_m") else np.int64
        )
        for name in ("gid", "x_m", "y_m", "h_m", "count")
    }
    out["desc"] = desc.copy()
    return out
