"""What the engine reads and writes while it runs: the :class:`RunContext` protocol.

The engine never imports the store. It reads detections, frame footprints and image crops,
and keeps operator state, through the small protocols here; ``pipeline`` and ``store``
implement them over DuckDB, and :class:`MemoryContext` implements them over in-memory tables
for tests and for ``skyquery run --detections``.

* :class:`DetectionSource` gives the detections of one model for some flights.
* :class:`FootprintIndex` gives the frames' footprints per flight: "was this place visible
  at time t?" (Merge, ToMatrix's zero observations, Priority's resets, TTLRates).
* :class:`StateStore` keeps bytes by key between batches (operator state, materialised
  outputs), so a restarted server carries on where it stopped.
* :class:`CropProvider` cuts a detection's image crop out of the video (Merge's similarity
  test). It may be absent (``crops is None``); Merge then skips the similarity condition.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from skyquery.engine.dataframes import Detections, Footprints
from skyquery.errors import NotFoundError, ParamError
from skyquery.geo.crs import Region


@dataclass(frozen=True)
class VideoBatch:
    """What ``Video`` stands for in one batch: the flights whose video is new."""

    flight_ids: tuple[str, ...]


@runtime_checkable
class DetectionSource(Protocol):
    """Detections per model name and flight."""

    def models(self) -> Collection[str]:
        """The model names this source can serve."""
        ...

    def detections(self, model: str, flight_ids: Sequence[str]) -> Detections:
        """All detections of ``model`` in the frames of ``flight_ids``, in world metres."""
        ...


@runtime_checkable
class FootprintIndex(Protocol):
    """The ground footprint of every frame, per flight."""

    def footprints(self, flight_ids: Sequence[str]) -> Footprints:
        """The frames of ``flight_ids`` (in that order, each by frame index)."""
        ...


@runtime_checkable
class StateStore(Protocol):
    """Bytes by key, kept between batches."""

    def get(self, key: str) -> bytes | None:
        """The value at ``key``, or None."""
        ...

    def put(self, key: str, value: bytes) -> None:
        """Store ``value`` at ``key`` (replacing any older value)."""
        ...


@runtime_checkable
class CropProvider(Protocol):
    """Image crops of detections."""

    def crop(
        self, flight_id: str, frame_idx: int, box_px: tuple[float, float, float, float]
    ) -> npt.NDArray[np.uint8] | None:
        """The pixels of ``box_px`` (xmin, ymin, xmax, ymax) in that frame, or None."""
        ...


@runtime_checkable
class RunContext(Protocol):
    """Everything an operator may read while it runs.

    Attributes
    ----------
    region : Region
        The region frame (GeoJSON output, GeoJSON imports in lon/lat).
    bounds_m : (xmin, ymin, xmax, ymax)
        The extent that every matrix grid covers; fixed for a project, so that grids agree
        between batches.
    detections, footprints, state, crops
        The sources above; ``crops`` may be None.
    base_dir : Path
        Where relative ``Import`` paths are looked up when the program gives no directory.
    """

    region: Region
    bounds_m: tuple[float, float, float, float]
    detections: DetectionSource
    footprints: FootprintIndex
    state: StateStore
    crops: CropProvider | None
    base_dir: Path


@dataclass(frozen=True)
class BatchContext:
    """The run context as one batch sees it: the context plus which flights are in play.

    The executor builds one per batch and passes it to every operator.

    Attributes
    ----------
    ctx : RunContext
        The underlying context (its sources, state store, region, bounds).
    flights : tuple of str
        Every flight processed so far, this batch's included, in arrival order.
    new_flights : tuple of str
        This batch's flights.
    now_t : float
        The time the results describe: the latest frame time of any flight so far (NaN
        before any frame).
    start_t : float
        The earliest frame time of any flight so far.
    cache : dict
        Scratch values shared by the operators of this batch only.
    memo : dict
        Values derived from one flight's frames alone (they never change once the flight is
        in), which the executor keeps from batch to batch, so that each is computed once.
    """

    ctx: RunContext
    flights: tuple[str, ...]
    new_flights: tuple[str, ...]
    now_t: float
    start_t: float
    cache: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)
    memo: dict[Any, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def region(self) -> Region:
        """The region frame."""
        return self.ctx.region

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        """The extent every grid covers."""
        return self.ctx.bounds_m

    @property
    def detections(self) -> DetectionSource:
        """The detection source."""
        return self.ctx.detections

    @property
    def crops(self) -> CropProvider | None:
        """The crop provider, or None."""
        return self.ctx.crops

    @property
    def base_dir(self) -> Path:
        """Where relative Import paths are looked up."""
        return self.ctx.base_dir

    def all_footprints(self) -> Footprints:
        """The footprints of every flight so far (read once per batch)."""
        if "footprints" not in self.cache:
            self.cache["footprints"] = self.ctx.footprints.footprints(list(self.flights))
        out: Footprints = self.cache["footprints"]
        return out


# ------------------------------------------------------------------ in memory


@dataclass
class MemoryDetections:
    """A :class:`DetectionSource` over one in-memory table (its ``model`` column names it)."""

    table: Detections
    _models: list[str] | None = field(default=None, init=False, repr=False, compare=False)
    _rows: dict[tuple[str, str], npt.NDArray[np.int64]] | None = field(
        default=None, init=False, repr=False, compare=False
    )

    def models(self) -> Collection[str]:
        """Every model name in the table (found once)."""
        if self._models is None:
            m = self.table.model
            heads = m[np.flatnonzero(np.append(True, m[1:] != m[:-1]))] if len(m) else m
            self._models = sorted(set(heads.tolist()))
        return self._models

    def detections(self, model: str, flight_ids: Sequence[str]) -> Detections:
        """The rows of ``model`` in ``flight_ids``, flights in the order given."""
        if model not in self.models():
            raise NotFoundError(
                f"expected detections of model {model!r}, found models {list(self.models())}"
            )
        d = self.table
        rows = self._index()
        none = np.zeros(0, np.int64)
        parts = []
        for f in flight_ids:
            sub = d[rows.get((model, f), none)]
            parts.append(sub[np.lexsort((sub.id, sub.frame_idx))])
        return Detections.concat(parts) if parts else d[none]

    def _index(self) -> dict[tuple[str, str], npt.NDArray[np.int64]]:
        """The table's rows of each ``(model, flight)``, in table order (found once).

        Tables come grouped by flight, so the groups are found from the runs of equal
        ``(model, flight_id)`` (one Python step per run, not per row).
        """
        if self._rows is None:
            d = self.table
            n = len(d)
            fid, mod = d.flight_id, d.model
            head = np.ones(n, bool)
            head[1:] = (fid[1:] != fid[:-1]) | (mod[1:] != mod[:-1])
            starts = np.flatnonzero(head)
            codes: dict[tuple[str, str], int] = {}
            keys = zip(mod[starts].tolist(), fid[starts].tolist(), strict=True)
            run_code = np.fromiter(
                (codes.setdefault((str(m), str(f)), len(codes)) for m, f in keys),
                np.int64,
                len(starts),
            )
            row_code = np.repeat(run_code, np.diff(np.append(starts, n)))
            order = np.argsort(row_code, kind="stable").astype(np.int64)
            cuts = np.searchsorted(row_code[order], np.arange(len(codes) + 1))
            self._rows = {k: order[cuts[c] : cuts[c + 1]] for k, c in codes.items()}
        return self._rows


@dataclass
class MemoryFootprints:
    """A :class:`FootprintIndex` over one in-memory :class:`Footprints` table."""

    table: Footprints

    def footprints(self, flight_ids: Sequence[str]) -> Footprints:
        """The frames of ``flight_ids`` ordered by flight (as given), then frame index."""
        f = self.table
        parts = []
        for fid in flight_ids:
            sub = f[f.flight_id == fid]
            parts.append(sub[np.argsort(sub.frame_idx, kind="stable")])
        return Footprints.concat(parts) if parts else f[np.zeros(len(f), bool)]


@dataclass
class MemoryState:
    """A :class:`StateStore` in a dict."""

    data: dict[str, bytes] = field(default_factory=dict)

    def get(self, key: str) -> bytes | None:
        """The value at ``key``, or None."""
        return self.data.get(key)

    def put(self, key: str, value: bytes) -> None:
        """Store ``value`` at ``key``."""
        if not isinstance(value, bytes):
            raise ParamError(f"state values must be bytes, got {type(value).__name__}")
        self.data[key] = value

    def __iter__(self) -> Iterator[str]:
        return iter(self.data)


@dataclass
class StagedState:
    """A :class:`StateStore` that keeps every ``put`` aside until :meth:`commit`.

    ``skyquery run --store`` writes its outputs before the state moves on: the executor
    saves into this, the outputs are written, and only then does :meth:`commit` hand the
    new values to the underlying store, in one transaction when the store has
    ``put_many`` (:class:`skyquery.store.state.StoreState` does). Until then ``get`` sees
    the staged values first, so the run itself reads what it wrote.

    Examples
    --------
    >>> base = MemoryState()
    >>> st = StagedState(base)
    >>> st.put("k", b"1")
    >>> st.get("k"), base.get("k")
    (b'1', None)
    >>> st.commit(); base.get("k")
    b'1'
    """

    inner: StateStore
    pending: dict[str, bytes] = field(default_factory=dict)

    def get(self, key: str) -> bytes | None:
        """The staged value at ``key``, else the underlying store's."""
        return self.pending[key] if key in self.pending else self.inner.get(key)

    def put(self, key: str, value: bytes) -> None:
        """Stage ``value`` at ``key``."""
        if not isinstance(value, bytes):
            raise ParamError(f"state values must be bytes, got {type(value).__name__}")
        self.pending[key] = value

    def commit(self) -> None:
        """Write every staged value to the underlying store (all at once when it can)."""
        put_many = getattr(self.inner, "put_many", None)
        if put_many is not None:
            put_many(dict(self.pending))
        else:
            for k, v in self.pending.items():
                self.inner.put(k, v)
        self.pending.clear()


@dataclass
class AliasedDetections:
    """A :class:`DetectionSource` that also serves ``aliases`` (program name -> model).

    ``skyquery run --model car_model=groundtruth`` runs a program that names
    ``'car_model'`` on the ground truth until that model is registered.

    Examples
    --------
    >>> src = AliasedDetections(MemoryDetections(Detections.empty()), {"car_model": "m"})
    >>> sorted(src.models())
    []
    """

    source: DetectionSource
    aliases: Mapping[str, str]

    def models(self) -> Collection[str]:
        """The source's models and each alias whose model the source has."""
        have = list(self.source.models())
        return [*have, *(a for a, m in self.aliases.items() if m in have and a not in have)]

    def detections(self, model: str, flight_ids: Sequence[str]) -> Detections:
        """The detections of ``model`` (or of the model it is an alias of)."""
        return self.source.detections(self.aliases.get(model, model), flight_ids)


def parse_model_aliases(items: Sequence[str]) -> dict[str, str]:
    """``["car_model=groundtruth"]`` as ``{"car_model": "groundtruth"}``.

    Examples
    --------
    >>> parse_model_aliases(["car_model=groundtruth", "ped_model = groundtruth"])
    {'car_model': 'groundtruth', 'ped_model': 'groundtruth'}
    """
    out: dict[str, str] = {}
    for item in items:
        name, eq, model = item.partition("=")
        if not eq or not name.strip() or not model.strip():
            raise ParamError(
                f"expected --model NAME=MODEL (e.g. car_model=groundtruth), got {item!r}"
            )
        out[name.strip()] = model.strip()
    return out


@dataclass
class MemoryCrops:
    """A :class:`CropProvider` from ready crops keyed by ``(flight_id, frame_idx, box_px)``.

    Tests give crops directly; a lookup matches on flight and frame and takes the crop whose
    box centre is nearest to the asked box.
    """

    crops: Mapping[
        tuple[str, int], Sequence[tuple[tuple[float, float, float, float], npt.NDArray[np.uint8]]]
    ]

    def crop(
        self, flight_id: str, frame_idx: int, box_px: tuple[float, float, float, float]
    ) -> npt.NDArray[np.uint8] | None:
        """The stored crop nearest to ``box_px`` in that frame, or None."""
        items = self.crops.get((flight_id, int(frame_idx)), ())
        if not items:
            return None
        cx, cy = (box_px[0] + box_px[2]) / 2, (box_px[1] + box_px[3]) / 2
        dist = [abs((b[0] + b[2]) / 2 - cx) + abs((b[1] + b[3]) / 2 - cy) for b, _ in items]
        return items[int(np.argmin(dist))][1]


@dataclass
class MemoryContext:
    """A :class:`RunContext` over in-memory tables (tests, ``skyquery run --detections``).

    Examples
    --------
    >>> ctx = MemoryContext.from_tables(Detections.empty(), Footprints.empty(),
    ...                                 bounds_m=(0.0, 0.0, 100.0, 100.0))
    >>> ctx.bounds_m
    (0.0, 0.0, 100.0, 100.0)
    """

    region: Region
    bounds_m: tuple[float, float, float, float]
    detections: DetectionSource
    footprints: FootprintIndex
    state: StateStore
    crops: CropProvider | None = None
    base_dir: Path = field(default_factory=Path)

    @classmethod
    def from_tables(
        cls,
        detections: Detections | DetectionSource,
        footprints: Footprints,
        *,
        bounds_m: tuple[float, float, float, float],
        region: Region | None = None,
        state: StateStore | None = None,
        crops: CropProvider | None = None,
        base_dir: str | Path = ".",
    ) -> MemoryContext:
        """A context over a detections table (or any source) and a footprints table."""
        xmin, ymin, xmax, ymax = (float(v) for v in bounds_m)
        if not (xmax > xmin and ymax > ymin):
            raise ParamError(f"bounds_m must have xmax > xmin and ymax > ymin, got {bounds_m}")
        source = MemoryDetections(detections) if isinstance(detections, Detections) else detections
        return cls(
            region=region or Region("local", 0.0, 0.0),
            bounds_m=(xmin, ymin, xmax, ymax),
            detections=source,
            footprints=MemoryFootprints(footprints),
            state=state if state is not None else MemoryState(),
            crops=crops,
            base_dir=Path(base_dir),
        )
