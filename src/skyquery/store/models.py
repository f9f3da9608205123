"""Registered detection models: the name → model-directory table of a project.

Table ``detect_models``: name (primary key), model_dir (an absolute path), cls, registered_t.
The models themselves live on disk (:mod:`skyquery.detect.registry` reads them); the store
keeps only which directory a name means, so that ``ObjectDetection(Video, 'NAME')`` and
``skyquery detect run --model NAME`` resolve it. Registering a name again replaces it.
"""

from __future__ import annotations

import time
from pathlib import Path

from skyquery.errors import NotFoundError
from skyquery.store.catalog import Catalog

_SCHEMA = """
CREATE TABLE IF NOT EXISTS detect_models (
    name VARCHAR PRIMARY KEY, model_dir VARCHAR NOT NULL, cls VARCHAR NOT NULL,
    registered_t DOUBLE NOT NULL);
"""


def _ensure(cat: Catalog) -> None:
    with cat.transaction() as cur:
        cur.execute(_SCHEMA)


def register_model(cat: Catalog, name: str, model_dir: str | Path, cls: str) -> None:
    """Record that ``name`` means the model directory ``model_dir`` (of class ``cls``)."""
    with cat.transaction() as cur:
        cur.execute(_SCHEMA)
        cur.execute("DELETE FROM detect_models WHERE name = ?", [name])
        cur.execute(
            "INSERT INTO detect_models VALUES (?, ?, ?, ?)",
            [name, str(Path(model_dir).resolve()), cls, time.time()],
        )


def model_dir(cat: Catalog, name: str) -> Path:
    """The model directory registered as ``name``; :class:`NotFoundError` when none is."""
    _ensure(cat)
    rows = cat.query("SELECT model_dir FROM detect_models WHERE name = ?", [name])
    if rows.num_rows == 0:
        known = ", ".join(sorted(registered_models(cat))) or "none"
        raise NotFoundError(
            f"expected a detection model {name!r} registered in store {cat.path}, found "
            f"none (registered: {known}; add one with skyquery detect register)"
        )
    return Path(rows["model_dir"][0].as_py())


def registered_models(cat: Catalog) -> dict[str, Path]:
    """Every registered name and its model directory (none in a store without the table;
    this reads only, so that it works on a read-only catalog)."""
    present = cat.query(
        "SELECT count(*) AS n FROM information_schema.tables WHERE table_name = 'detect_models'"
    )
    if present["n"][0].as_py() == 0:
        return {}
    rows = cat.query("SELECT name, model_dir FROM detect_models ORDER BY name")
    return {r["name"]: Path(r["model_dir"]) for r in rows.to_pylist()}
