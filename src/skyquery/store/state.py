"""Operator state in the store: bytes by key in one ``engine_state`` table.

The analytics engine keeps its operators' state (open tracks, merged sequences, every
node's output) between batches through a small ``get``/``put`` protocol
(:class:`skyquery.engine.context.StateStore`). :class:`StoreState` implements it over the
project's DuckDB catalog, so that a restarted ``skyquery run`` or server carries on where
the last one stopped. The table is created on first use and leaves ``catalog.py``'s schema
alone::

    engine_state   key VARCHAR PRIMARY KEY, value BLOB, updated_t DOUBLE
"""

from __future__ import annotations

import duckdb

from skyquery.errors import ParamError, StoreError
from skyquery.store.catalog import Catalog, now_t

_TABLE = (
    "CREATE TABLE IF NOT EXISTS engine_state ("
    "key VARCHAR PRIMARY KEY, value BLOB NOT NULL, updated_t DOUBLE NOT NULL)"
)


class StoreState:
    """A key-value :class:`~skyquery.engine.context.StateStore` in the catalog.

    Examples
    --------
    >>> with Catalog.open(":memory:") as cat:
    ...     st = StoreState(cat)
    ...     st.put("a", b"1")
    ...     st.get("a"), st.get("b")
    (b'1', None)
    """

    def __init__(self, catalog: Catalog) -> None:
        self.catalog = catalog
        try:
            with catalog.transaction() as cur:
                cur.execute(_TABLE)
        except duckdb.Error as e:
            raise StoreError(
                f"store {catalog.path}: expected a writable store for engine state, got: {e}"
            ) from e

    def get(self, key: str) -> bytes | None:
        """The value at ``key``, or None."""
        rows = self.catalog.query("SELECT value FROM engine_state WHERE key = ?", [key])
        if rows.num_rows == 0:
            return None
        value = rows["value"][0].as_py()
        return bytes(value)

    def put(self, key: str, value: bytes) -> None:
        """Store ``value`` at ``key``, replacing any older value."""
        if not isinstance(value, bytes):
            raise ParamError(f"state values must be bytes, got {type(value).__name__}")
        with self.catalog.transaction() as cur:
            cur.execute(
                "INSERT OR REPLACE INTO engine_state VALUES (?, ?, ?)", [key, value, now_t()]
            )

    def put_many(self, items: dict[str, bytes]) -> None:
        """Store every ``key: value`` of ``items`` in one transaction: all or none."""
        bad = [k for k, v in items.items() if not isinstance(v, bytes)]
        if bad:
            raise ParamError(f"state values must be bytes, got another type at {bad[0]!r}")
        t = now_t()
        with self.catalog.transaction() as cur:
            for key, value in items.items():
                cur.execute("INSERT OR REPLACE INTO engine_state VALUES (?, ?, ?)", [key, value, t])

    def keys(self) -> list[str]:
        """Every stored key, sorted."""
        rows = self.catalog.query("SELECT key FROM engine_state ORDER BY key")
        return [str(k) for k in rows["key"].to_pylist()]
