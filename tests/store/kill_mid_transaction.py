"""Fault injection: run the ``skyquery`` CLI and kill the process inside a store transaction.

Usage (what the ``killed_cli`` fixture of ``conftest.py`` runs)::

    python kill_mid_transaction.py "INSERT INTO flights" ingest DIR --store DB

The catalog's transactions hand out a cursor that, once a statement starting with
the given SQL has run, prints what the open transaction holds on stderr
(``killed after 'INSERT INTO flights': telemetry=22 flights=2``) and ends the
process with ``os._exit(75)``: no ``COMMIT``, no ``ROLLBACK``, no clean-up, as
when a machine loses power. The production code has no hook for this.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from skyquery.store.catalog import Catalog

#: The exit status of a killed process (EX_TEMPFAIL), so a test can tell it from a failure.
KILLED = 75


class _DyingCursor:
    """A DuckDB cursor that ends the process right after one statement has run."""

    def __init__(self, cur: Any, kill_after: str) -> None:
        self._cur = cur
        self._kill_after = kill_after

    def execute(self, sql: str, *args: Any, **kwargs: Any) -> Any:
        result = self._cur.execute(sql, *args, **kwargs)
        if sql.lstrip().startswith(self._kill_after):
            held = {
                t: self._cur.execute(f"SELECT count(*) FROM {t}").fetchone()[0]
                for t in ("telemetry", "flights")
            }
            counts = " ".join(f"{t}={n}" for t, n in held.items())
            print(f"killed after {self._kill_after!r}: {counts}", file=sys.stderr, flush=True)
            os._exit(KILLED)
        return result

    def __getattr__(self, name: str) -> Any:
        return getattr(self._cur, name)


def _install(kill_after: str) -> None:
    real = Catalog.transaction

    @contextmanager
    def transaction(self: Catalog) -> Iterator[Any]:
        with real(self) as cur:
            yield _DyingCursor(cur, kill_after)

    Catalog.transaction = transaction  # type: ignore[method-assign,assignment]


if __name__ == "__main__":
    _install(sys.argv[1])
    from skyquery.cli.app import main

    sys.exit(main(sys.argv[2:]))
