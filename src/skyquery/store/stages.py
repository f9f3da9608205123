"""Which processing stages each flight has finished, committed with what they wrote.

Table ``process_stages``: flight_id, stage (``'align'`` or ``'detect'``), key (the
alignment method or the detection model), done_t. A stage's mark is written in the same
transaction as its rows (:func:`commit_alignment`: the frames and the region's global
groups; :func:`commit_detections`: one model's detections), so that a process killed at
any point leaves either the rows and the mark, or neither: ``skyquery process`` then
redoes exactly the stages without a mark, and nothing is written twice.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from skyquery.align.frames_table import FramesTable
from skyquery.store.catalog import Catalog
from skyquery.store.groups import save_groups

_SCHEMA = """
CREATE TABLE IF NOT EXISTS process_stages (
    flight_id VARCHAR NOT NULL, stage VARCHAR NOT NULL, key VARCHAR NOT NULL,
    done_t DOUBLE NOT NULL, PRIMARY KEY (flight_id, stage, key));
"""

#: The stages with a mark (ingest and the engine's update keep their own records).
STAGES = ("align", "detect")


def done(cat: Catalog) -> set[tuple[str, str, str]]:
    """Every finished ``(flight_id, stage, key)``."""
    with cat.transaction() as cur:
        cur.execute(_SCHEMA)
    rows = cat.query("SELECT flight_id, stage, key FROM process_stages").to_pylist()
    return {(r["flight_id"], r["stage"], r["key"]) for r in rows}


def _mark(cur: Any, flight_id: str, stage: str, key: str) -> None:
    cur.execute(_SCHEMA)
    cur.execute(
        "DELETE FROM process_stages WHERE flight_id = ? AND stage = ? AND key = ?",
        [flight_id, stage, key],
    )
    cur.execute(
        "INSERT INTO process_stages VALUES (?, ?, ?, ?)", [flight_id, stage, key, time.time()]
    )


def commit_alignment(
    cat: Catalog,
    flight_id: str,
    method: str,
    frames: FramesTable,
    region: str,
    groups: Mapping[str, Any] | None,
) -> None:
    """One flight's aligned frames, the region's global groups after it (fast methods) and
    the ``('align', method)`` mark, in one transaction."""
    with cat.transaction() as cur:
        cat.put_frames(flight_id, frames, cur=cur)
        if groups is not None:
            save_groups(cat, region, dict(groups), cur=cur)
        _mark(cur, flight_id, "align", method)


def commit_detections(
    cat: Catalog, flight_id: str, model: str, detections: Mapping[str, Any]
) -> int:
    """One model's detections of a flight (replacing that model's earlier rows) and the
    ``('detect', model)`` mark, in one transaction; returns the rows written."""
    return commit_detection_parts(cat, flight_id, model, [detections])


def commit_detection_parts(
    cat: Catalog, flight_id: str, model: str, parts: Iterable[Mapping[str, Any]]
) -> int:
    """:func:`commit_detections` from the detections in parts (read one at a time, so
    memory holds one part), all in one transaction: a failure part-way leaves the model's
    earlier rows and no mark. Returns the rows written."""
    total = 0
    with cat.transaction() as cur:
        first = True
        for part in parts:
            n = len(part["frame_idx"])
            cols = {**part, "model": np.full(n, model, dtype=object)}
            ids = cat.put_detections(flight_id, cols, replace=first, model=model, cur=cur)
            total += len(ids)
            first = False
        if first:
            raise ValueError(f"expected at least one part of {model!r} detections, got none")
        _mark(cur, flight_id, "detect", model)
    return total
