"""What every route shares: the open store, the server's folders, the event hub, the jobs.

One :class:`ServerContext` per app (``app.state.server``). The server owns its store: it
opens the DuckDB file read-write once (``docs/api.md``, "Who owns the store") and every read
runs on its own cursor. Its folder (``data_dir``) holds ``programs/``, ``uploads/`` and
``outputs/``. :attr:`generation` counts changes to what tiles and caches show (an ingest, a
finished run), so cached answers are keyed by it.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path

from skyquery.pipeline.context import StoreDetections
from skyquery.server.dataframes import Dataframes
from skyquery.server.events import EventHub
from skyquery.server.flightdirs import FlightDirs
from skyquery.server.jobs import JobQueue
from skyquery.server.programs import ProgramStore
from skyquery.store.catalog import Catalog

#: The default upload limit, bytes (2 GiB).
DEFAULT_MAX_UPLOAD_BYTES = 2 * 1024**3


def default_data_dir(store_path: Path) -> Path:
    """``<store stem>-server/`` beside the store file."""
    return store_path.parent / f"{store_path.stem}-server"


@dataclass
class ServerContext:
    """The server's shared state (see the module docstring)."""

    store_path: Path
    catalog: Catalog
    data_dir: Path
    token: str
    hub: EventHub
    jobs: JobQueue
    programs: ProgramStore
    dataframes: Dataframes
    max_upload_bytes: int = DEFAULT_MAX_UPLOAD_BYTES
    #: Flights shown from their directories (the demo's loop with video off).
    flight_dirs: FlightDirs = field(default_factory=FlightDirs)
    generation: int = 0
    closed: bool = False
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _models: tuple[int, list[str]] | None = field(default=None, repr=False)

    @property
    def uploads_dir(self) -> Path:
        """Where uploaded flights are kept (ingest points at them)."""
        return self.data_dir / "uploads"

    @property
    def cache_dir(self) -> Path:
        """Scratch files the server derives from the store (the region layers for tiles)."""
        return self.data_dir / "cache"

    def model_names(self) -> list[str]:
        """The detection models the store serves (``groundtruth`` first), cached per
        generation: a check as the user types does not scan the detections each time."""
        with self._lock:
            gen = self.generation
            if self._models is not None and self._models[0] == gen:
                return self._models[1]
        names = list(StoreDetections(self.catalog).models())
        with self._lock:
            self._models = (gen, names)
        return names

    def bump(self) -> None:
        """Say that the store's flights, frames or a run's outputs changed."""
        with self._lock:
            self.generation += 1

    def close(self) -> None:
        """Stop the jobs and close the store (a second call does nothing)."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
        self.jobs.close()
        self.catalog.close()
