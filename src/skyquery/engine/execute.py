"""Incremental execution of a plan: each new flight (or group of flights) is one batch.

The executor keeps every node's full output. For each batch it walks the DAG in order and,
by the operator's ``mode`` (see :mod:`skyquery.engine.registry`):

* ``append`` operators (ObjectDetection, ObjectTracking, Select) run on the new input rows
  only; those rows, sorted by id, are this batch's new rows as they are (no diff), and the
  full output is the merge of two sorted runs, the previous output and the new rows (linear
  time: nothing already there is re-sorted or compared);
* ``stateful`` operators (Merge) fold the new input rows into their previous output;
* ``pure`` operators (ToMatrix, Aggregate, ...) are vectorised and recompute their output
  from their full inputs.

When an input of an ``append`` or ``stateful`` operator changed in place this batch (a
merged sequence grew), the operator recomputes from its full inputs instead, so results never
depend on how flights were batched. A one-input operator may shorten that recomputation
with an ``update_delta(ctx, previous, full_input, removed, added)`` method (Select, and
ToMatrix with Count or CountNew): it gets its previous output, its full current input, the
input rows that left or changed (their old versions) and the new or changed rows, and
returns its new full output, or None to ask for the full recomputation.

After each batch, every output is sorted by its key (detections and sequences by id,
matrix rows by cell and time), and, except for the append path above, the rows that are
new or changed are found by comparing with the previous output.

State (Arrow IPC bytes in the context's state store) is saved incrementally, so that a
restarted executor carries on where the last one stopped: an ``append`` node writes only
this batch's new rows, as one chunk keyed by the batch number, and its full output is the
merge of its chunks; any other node rewrites its output only when it changed. The meta
record (flights, times, the chunk list of each node) is written last.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from skyquery.engine.context import BatchContext, RunContext, VideoBatch
from skyquery.engine.dataframes import Frame
from skyquery.engine.dataframes.diff import canonical, diff, merge_runs
from skyquery.engine.dataframes.serialise import pack_frames, unpack_frames
from skyquery.engine.operators import operators
from skyquery.engine.plan import Plan, Ref
from skyquery.engine.registry import Operator
from skyquery.errors import ParamError

#: Key prefix of everything the executor keeps in the state store.
STATE_PREFIX = "engine/"


class Output:
    """A named dataframe after a batch: all its rows (``frame``), and the rows new in this
    batch (``new``).

    ``frame`` may be built when first read: the full output of an ``append`` node is kept
    as sorted runs (one per batch) and merged only when someone asks for it.
    """

    __slots__ = ("_frame", "name", "new")

    def __init__(self, name: str, frame: Frame | _Runs, new: Frame) -> None:
        self.name = name
        self._frame = frame
        self.new = new

    @property
    def frame(self) -> Frame:
        """Every row of the dataframe, in key order."""
        return self._frame.frame() if isinstance(self._frame, _Runs) else self._frame

    def __repr__(self) -> str:
        return f"Output({self.name!r}, new={len(self.new)} rows)"


class _Runs:
    """One output port kept as canonical runs with distinct keys; merged on first read."""

    __slots__ = ("runs",)

    def __init__(self, runs: list[Frame]) -> None:
        self.runs = runs

    def add(self, f: Frame) -> _Runs:
        """These runs and ``f`` (a new object; nothing is copied)."""
        return _Runs([*self.runs, f]) if len(f) else self

    def frame(self) -> Frame:
        """The merged rows (cached)."""
        if len(self.runs) > 1:
            self.runs = [merge_runs(self.runs)]
        return self.runs[0]


class Executor:
    """Runs a :class:`~skyquery.engine.plan.Plan` batch by batch over a run context.

    Parameters
    ----------
    plan
        From :func:`~skyquery.engine.plan.plan_project`.
    ctx
        The run context; its state store holds the outputs between batches.
    persist
        Save every output to ``ctx.state`` after each batch (and load them at start).

    Examples
    --------
    >>> from skyquery.engine import parse_project
    >>> from skyquery.engine.plan import plan_project
    >>> from skyquery.engine.context import MemoryContext
    >>> from skyquery.engine.dataframes import Detections, Footprints
    >>> plan = plan_project(parse_project([("a.sky", "c = ConstRates()")]))
    >>> ctx = MemoryContext.from_tables(Detections.empty(), Footprints.empty(),
    ...                                 bounds_m=(0.0, 0.0, 10.0, 10.0))
    >>> len(Executor(plan, ctx).run_batch([])["c"].frame)
    4
    """

    def __init__(self, plan: Plan, ctx: RunContext, *, persist: bool = True) -> None:
        self.plan = plan
        self.ctx = ctx
        self.persist = persist
        registry = operators()
        self.ops: list[Operator[Any]] = [registry[n.op](n.params) for n in plan.nodes]
        # Each node's output ports, as sorted runs (see _Runs).
        self._acc: dict[int, tuple[_Runs, ...]] = {}
        self.flights: list[str] = []
        self.start_t = float("nan")
        self.now_t = float("nan")
        #: Seconds each node took in the last batch, by node id (for benchmarks).
        self.timings: dict[int, float] = {}
        # Per-flight derived values (BatchContext.memo), kept between batches.
        self._memo: dict[object, object] = {}
        #: Batches run so far (saved with the state; chunk keys carry it).
        self.batch = 0
        # What each node must save after this batch: a new chunk, or its full output.
        self._dirty: dict[int, tuple[str, tuple[Frame, ...]]] = {}
        # The state-store keys that hold each node's output, by node id.
        self._chunks: dict[int, list[str]] = {}
        if persist:
            self._load()

    # --------------------------------------------------------------- running

    def run_batch(self, flight_ids: Sequence[str]) -> dict[str, Output]:
        """Process the flights of one batch (already processed ones are skipped).

        Returns
        -------
        dict
            Every named dataframe of the plan: its full rows and this batch's new rows.
        """
        new_flights = tuple(dict.fromkeys(f for f in flight_ids if f not in self.flights))
        self.flights.extend(new_flights)
        foot = self.ctx.footprints.footprints(list(new_flights))
        if len(foot):
            self.start_t = float(np.nanmin([np.nanmin(foot.t), self.start_t]))
            self.now_t = float(np.nanmax([np.nanmax(foot.t), self.now_t]))
        bctx = BatchContext(
            self.ctx, tuple(self.flights), new_flights, self.now_t, self.start_t, memo=self._memo
        )
        new_rows: dict[int, tuple[Frame, ...]] = {}
        appended: dict[int, tuple[bool, ...]] = {}
        # Each recomputed node's full output before this batch (for update_delta).
        before: dict[int, tuple[Frame, ...]] = {}
        for node, op in zip(self.plan.nodes, self.ops, strict=True):
            new_in: list[Any] = []
            app_in: list[bool] = []
            for r in node.inputs:
                if r.node < 0:
                    new_in.append(VideoBatch(new_flights))
                    app_in.append(True)
                else:
                    new_in.append(new_rows[r.node][r.port])
                    app_in.append(appended[r.node][r.port])
            acc = self._acc.get(node.id)
            t_start = time.perf_counter()
            incremental = all(app_in)
            if op.mode == "append" and incremental and acc is not None:
                # Only the new rows are computed; they are appended as one more sorted run.
                delta = tuple(canonical(d) for d in _as_tuple(op.run(bctx, *new_in)))
                self._acc[node.id] = tuple(a.add(d) for a, d in zip(acc, delta, strict=True))
                new_rows[node.id] = delta
                appended[node.id] = tuple(True for _ in delta)
                if any(len(d) for d in delta):
                    self._dirty[node.id] = ("chunk", delta)
                self.timings[node.id] = time.perf_counter() - t_start
                continue
            prev = None if acc is None else tuple(a.frame() for a in acc)
            if prev is not None:
                before[node.id] = prev
            delta_out = None
            if prev is not None and not (op.mode == "stateful" and incremental):
                delta_out = self._update_delta(op, node.inputs, bctx, prev, new_rows,
                                               appended, before)  # fmt: skip
            if op.mode == "stateful" and incremental and prev is not None:
                out = _as_tuple(op.update(bctx, prev[0], *new_in))
            elif delta_out is not None:
                out = delta_out
            else:
                # Recompute from the full inputs (merged here, only when needed).
                full_in = [
                    VideoBatch(tuple(self.flights))
                    if r.node < 0
                    else self._acc[r.node][r.port].frame()
                    for r in node.inputs
                ]
                if op.mode == "stateful":
                    out = _as_tuple(op.update(bctx, None, *full_in))
                else:
                    out = _as_tuple(op.run(bctx, *full_in))
            out = tuple(canonical(f) for f in out)
            diffs = [diff(None if prev is None else prev[k], f) for k, f in enumerate(out)]
            self._acc[node.id] = tuple(_Runs([f]) for f in out)
            new_rows[node.id] = tuple(d[0] for d in diffs)
            appended[node.id] = tuple(d[1] for d in diffs)
            unchanged = prev is not None and all(len(d[0]) == 0 and d[1] for d in diffs)
            if not unchanged:
                self._dirty[node.id] = ("full", out)
            self.timings[node.id] = time.perf_counter() - t_start
        self.batch += 1
        if self.persist:
            self._save()
        self._dirty = {}
        return {
            name: Output(name, self._acc[ref.node][ref.port], new_rows[ref.node][ref.port])
            for name, ref in self.plan.names.items()
        }

    def _update_delta(
        self,
        op: Operator[Any],
        inputs: Sequence[Ref],
        bctx: BatchContext,
        prev: tuple[Frame, ...],
        new_rows: dict[int, tuple[Frame, ...]],
        appended: dict[int, tuple[bool, ...]],
        before: dict[int, tuple[Frame, ...]],
    ) -> tuple[Frame, ...] | None:
        """The output of a one-input node from its previous output and its input's change.

        An operator that defines ``update_delta(ctx, previous, full_input, removed, added)``
        (the input rows that left or changed, their new versions and the new rows) gets
        them here instead of its full input; it returns None when it must recompute.
        """
        fn = getattr(op, "update_delta", None)
        if fn is None or len(inputs) != 1 or len(prev) != 1 or inputs[0].node < 0:
            return None
        r = inputs[0]
        cur_in = self._acc[r.node][r.port].frame()
        added = new_rows[r.node][r.port]
        removed: Frame | None = None
        if not appended[r.node][r.port]:
            old_in = before.get(r.node)
            if old_in is None:
                return None
            removed = diff(cur_in, old_in[r.port])[0]
        out = fn(bctx, prev[0], cur_in, removed, added)
        return None if out is None else _as_tuple(out)

    def frame(self, name: str) -> Frame:
        """The full rows of a named dataframe (after the last batch)."""
        if name not in self.plan.names:
            raise ParamError(
                f"expected a dataframe name in {sorted(self.plan.names)}, got {name!r}"
            )
        ref: Ref = self.plan.names[name]
        if ref.node not in self._acc:
            raise ParamError(f"no batch has run yet, so {name!r} has no rows")
        return self._acc[ref.node][ref.port].frame()

    # ----------------------------------------------------------- persistence

    def _save(self) -> None:
        """Write this batch's chunks and changed outputs, then the meta record."""
        st = self.ctx.state
        for node in self.plan.nodes:
            if node.id not in self._dirty:
                continue
            how, frames = self._dirty[node.id]
            key = f"{STATE_PREFIX}{node.key}/b{self.batch}"
            st.put(key, pack_frames(frames))
            # A chunk adds to the node's list; a full output replaces it.
            self._chunks[node.id] = (
                [*self._chunks.get(node.id, []), key] if how == "chunk" else [key]
            )
        meta = {
            "version": 2,
            "flights": self.flights,
            "start_t": self.start_t,
            "now_t": self.now_t,
            "batch": self.batch,
            "chunks": {self.plan.nodes[k].key: v for k, v in self._chunks.items()},
        }
        st.put(STATE_PREFIX + "meta", json.dumps(meta).encode())

    def _load(self) -> None:
        st = self.ctx.state
        raw = st.get(STATE_PREFIX + "meta")
        if raw is None:
            return
        meta = json.loads(raw)
        saved: dict[str, list[str]] = meta.get("chunks", {})
        outputs: dict[int, tuple[_Runs, ...]] = {}
        chunks: dict[int, list[str]] = {}
        for node in self.plan.nodes:
            keys = saved.get(node.key)
            blobs = [st.get(k) for k in keys] if keys else [None]
            if any(b is None for b in blobs):
                # A node this state has never seen (the program changed): start over.
                return
            parts = [unpack_frames(b, len(node.types)) for b in blobs if b is not None]
            # Each chunk is one sorted run; they are merged when first read.
            outputs[node.id] = tuple(_Runs([p[k] for p in parts]) for k in range(len(node.types)))
            chunks[node.id] = list(keys or [])
        self._acc = outputs
        self._chunks = chunks
        self.flights = list(meta["flights"])
        self.start_t = float(meta["start_t"])
        self.now_t = float(meta["now_t"])
        self.batch = int(meta.get("batch", 0))


def run_plan(plan: Plan, ctx: RunContext, batches: Sequence[Sequence[str]]) -> dict[str, Frame]:
    """Run ``batches`` of flights in order (no persistence) and return every named frame."""
    ex = Executor(plan, ctx, persist=False)
    out: dict[str, Output] = {}
    for b in batches:
        out = ex.run_batch(b)
    if not out:
        out = ex.run_batch([])
    return {k: v.frame for k, v in out.items()}


def _as_tuple(x: Any) -> tuple[Frame, ...]:
    return x if isinstance(x, tuple) else (x,)
