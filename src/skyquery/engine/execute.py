"""Incremental execution of a plan: each new flight (or group of flights) is one batch.

The executor keeps every node's full output. For each batch it walks the DAG in order and,
by the operator's ``mode`` (see :mod:`skyquery.engine.registry`):

* ``append`` operators (ObjectDetection, ObjectTracking) run on the new input rows only and
  their output is appended;
* ``stateful`` operators (Merge) fold the new input rows into their previous output;
* ``pure`` operators (Select, ToMatrix, Aggregate, ...) are vectorised and recompute their
  output from their full inputs.

When an input of an ``append`` or ``stateful`` operator changed in place this batch (a
merged sequence grew), the operator recomputes from its full inputs instead, so results never
depend on how flights were batched. After each batch, every output is sorted by its key
(detections and sequences by id, matrix rows by cell and time), the rows that are new or
changed are reported, and every output is saved in the context's state store (Arrow IPC
bytes), so that a restarted executor carries on where the last one stopped.
"""

from __future__ import annotations

import io
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.ipc

from skyquery.engine.context import BatchContext, RunContext, VideoBatch
from skyquery.engine.frames import Detections, Frame, Matrix, Sequences
from skyquery.engine.plan import Plan, Ref
from skyquery.engine.registry import Operator, operators
from skyquery.errors import ParamError, StoreError

#: Key prefix of everything the executor keeps in the state store.
STATE_PREFIX = "engine/"


@dataclass(frozen=True)
class Output:
    """A named dataframe after a batch: all its rows, and the rows new in this batch."""

    name: str
    frame: Frame
    new: Frame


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
    >>> from skyquery.engine.frames import Detections, Footprints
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
        self.outputs: dict[int, tuple[Frame, ...]] = {}
        self.flights: list[str] = []
        self.start_t = float("nan")
        self.now_t = float("nan")
        #: Seconds each node took in the last batch, by node id (for benchmarks).
        self.timings: dict[int, float] = {}
        # Per-flight derived values (BatchContext.memo), kept between batches.
        self._memo: dict[object, object] = {}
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
        for node, op in zip(self.plan.nodes, self.ops, strict=True):
            full_in: list[Any] = []
            new_in: list[Any] = []
            app_in: list[bool] = []
            for r in node.inputs:
                if r.node < 0:
                    full_in.append(VideoBatch(tuple(self.flights)))
                    new_in.append(VideoBatch(new_flights))
                    app_in.append(True)
                else:
                    full_in.append(self.outputs[r.node][r.port])
                    new_in.append(new_rows[r.node][r.port])
                    app_in.append(appended[r.node][r.port])
            prev = self.outputs.get(node.id)
            t_start = time.perf_counter()
            incremental = all(app_in)
            if op.mode == "append":
                if incremental and prev is not None:
                    delta = _as_tuple(op.run(bctx, *new_in))
                    out = tuple(_concat(p, d) for p, d in zip(prev, delta, strict=True))
                else:
                    out = _as_tuple(op.run(bctx, *full_in))
            elif op.mode == "stateful":
                if incremental and prev is not None:
                    out = _as_tuple(op.update(bctx, prev[0], *new_in))
                else:
                    out = _as_tuple(op.update(bctx, None, *full_in))
            else:
                out = _as_tuple(op.run(bctx, *full_in))
            out = tuple(canonical(f) for f in out)
            diffs = [diff(None if prev is None else prev[k], f) for k, f in enumerate(out)]
            self.outputs[node.id] = out
            new_rows[node.id] = tuple(d[0] for d in diffs)
            appended[node.id] = tuple(d[1] for d in diffs)
            self.timings[node.id] = time.perf_counter() - t_start
        if self.persist:
            self._save()
        return {
            name: Output(name, self.outputs[ref.node][ref.port], new_rows[ref.node][ref.port])
            for name, ref in self.plan.names.items()
        }

    def frame(self, name: str) -> Frame:
        """The full rows of a named dataframe (after the last batch)."""
        if name not in self.plan.names:
            raise ParamError(
                f"expected a dataframe name in {sorted(self.plan.names)}, got {name!r}"
            )
        ref: Ref = self.plan.names[name]
        if ref.node not in self.outputs:
            raise ParamError(f"no batch has run yet, so {name!r} has no rows")
        return self.outputs[ref.node][ref.port]

    # ----------------------------------------------------------- persistence

    def _save(self) -> None:
        st = self.ctx.state
        meta = {"flights": self.flights, "start_t": self.start_t, "now_t": self.now_t}
        st.put(STATE_PREFIX + "meta", json.dumps(meta).encode())
        for node in self.plan.nodes:
            for port, f in enumerate(self.outputs[node.id]):
                st.put(f"{STATE_PREFIX}{node.key}/{port}", dump_frame(f))

    def _load(self) -> None:
        st = self.ctx.state
        raw = st.get(STATE_PREFIX + "meta")
        if raw is None:
            return
        meta = json.loads(raw)
        outputs: dict[int, tuple[Frame, ...]] = {}
        for node in self.plan.nodes:
            parts = [st.get(f"{STATE_PREFIX}{node.key}/{p}") for p in range(len(node.types))]
            if any(p is None for p in parts):
                # A node this state has never seen (the program changed): start over.
                return
            outputs[node.id] = tuple(load_frame(p) for p in parts if p is not None)
        self.outputs = outputs
        self.flights = list(meta["flights"])
        self.start_t = float(meta["start_t"])
        self.now_t = float(meta["now_t"])


def run_plan(plan: Plan, ctx: RunContext, batches: Sequence[Sequence[str]]) -> dict[str, Frame]:
    """Run ``batches`` of flights in order (no persistence) and return every named frame."""
    ex = Executor(plan, ctx, persist=False)
    out: dict[str, Output] = {}
    for b in batches:
        out = ex.run_batch(b)
    if not out:
        out = ex.run_batch([])
    return {k: v.frame for k, v in out.items()}


# ----------------------------------------------------------------- frame helpers


def _as_tuple(x: Any) -> tuple[Frame, ...]:
    return x if isinstance(x, tuple) else (x,)


def _concat(a: Frame, b: Frame) -> Frame:
    if isinstance(a, Detections) and isinstance(b, Detections):
        return Detections.concat([a, b])
    if isinstance(a, Sequences) and isinstance(b, Sequences):
        return Sequences.concat([a, b])
    if isinstance(a, Matrix) and isinstance(b, Matrix):
        return Matrix.concat([a, b])
    raise ParamError(f"cannot append {type(b).__name__} to {type(a).__name__}")


def canonical(f: Frame) -> Frame:
    """The frame's rows in key order: by id, or by (cell, time) for a matrix."""
    if isinstance(f, Matrix):
        return f.sorted()
    order = np.argsort(f.id, kind="stable")
    if np.all(order == np.arange(len(order))):
        return f
    return f[order]


def _row_keys(f: Frame) -> npt.NDArray[np.float64]:
    """What identifies a row (and its version), as an ``(n, k)`` float array."""
    if isinstance(f, Detections):
        return f.id.astype(np.float64)[:, None]
    if isinstance(f, Sequences):
        return f.signature()
    t = np.nan_to_num(f.t, nan=-1.0)
    return np.column_stack([f.i, f.j, t, f.value]).astype(np.float64)


def _present(old: npt.NDArray[np.float64], cur: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
    """For each row of ``cur``, whether an equal row is in ``old`` (NaN equals NaN)."""
    if len(cur) == 0 or len(old) == 0:
        return np.zeros(len(cur), bool)
    both = np.nan_to_num(np.concatenate([old, cur]), nan=np.inf, posinf=np.inf) + 0.0
    src = np.concatenate([np.zeros(len(old), np.int8), np.ones(len(cur), np.int8)])
    order = np.lexsort((src, *both.T[::-1]))
    s = both[order]
    same = np.ones(len(order), bool)
    same[1:] = np.all(s[1:] == s[:-1], axis=1)
    same[0] = False
    # Walk each run of equal rows: a cur row is present when its run holds an old row.
    run = np.cumsum(~same) - 1
    has_old = np.zeros(int(run[-1]) + 1, bool)
    has_old[run[src[order] == 0]] = True
    out = np.empty(len(order), bool)
    out[order] = has_old[run]
    return out[len(old) :]


def diff(prev: Frame | None, cur: Frame) -> tuple[Frame, bool]:
    """The rows of ``cur`` that ``prev`` lacks (new or changed), and whether ``cur`` only
    added rows to ``prev`` (every row of ``prev`` is still there, unchanged)."""
    if prev is None or len(prev) == 0:
        return cur, True
    old, keys = _row_keys(prev), _row_keys(cur)
    is_new = ~_present(old, keys)
    kept = _present(keys, old)
    return cur[is_new], bool(kept.all())


# ------------------------------------------------------------------ serialising


def _ipc(table: pa.Table) -> bytes:
    sink = io.BytesIO()
    with pa.ipc.new_stream(sink, table.schema) as w:
        w.write_table(table)
    return sink.getvalue()


def _unipc(data: bytes) -> pa.Table:
    return pa.ipc.open_stream(io.BytesIO(data)).read_all()


def _pack(kind: str, tables: dict[str, pa.Table]) -> bytes:
    blobs = {k: _ipc(t) for k, t in tables.items()}
    header = json.dumps({"kind": kind, "sizes": {k: len(v) for k, v in blobs.items()}}).encode()
    return len(header).to_bytes(4, "little") + header + b"".join(blobs.values())


def dump_frame(f: Frame) -> bytes:
    """Bytes of a frame (Arrow IPC inside), for the state store."""
    if isinstance(f, Detections):
        return _pack("detections", {"d": f.to_arrow()})
    if isinstance(f, Matrix):
        return _pack("matrix", {"m": f.to_arrow()})
    seq = pa.table({"id": f.id, "length": f.length, **{k: v for k, v in f.extra.items()}})
    return _pack(
        "sequences",
        {"pool": f.detections.to_arrow(), "seq": seq, "members": pa.table({"m": f.members})},
    )


def load_frame(data: bytes) -> Frame:
    """Inverse of :func:`dump_frame`."""
    try:
        n = int.from_bytes(data[:4], "little")
        header = json.loads(data[4 : 4 + n])
        pos = 4 + n
        tables = {}
        for k, size in header["sizes"].items():
            tables[k] = _unipc(data[pos : pos + size])
            pos += size
    except (ValueError, KeyError, pa.ArrowInvalid) as e:
        raise StoreError(f"expected a saved engine frame in the state store, got: {e}") from e
    kind = header["kind"]
    if kind == "detections":
        return Detections.from_arrow(tables["d"])
    if kind == "matrix":
        return Matrix.from_arrow(tables["m"])
    seq = tables["seq"]
    lengths = np.asarray(seq.column("length").to_numpy(), dtype=np.int64)
    extra = {
        c: np.asarray(seq.column(c).to_numpy())
        for c in seq.column_names
        if c not in ("id", "length")
    }
    return Sequences(
        np.asarray(seq.column("id").to_numpy(), dtype=np.int64),
        np.append(0, np.cumsum(lengths)).astype(np.int64),
        np.asarray(tables["members"].column("m").to_numpy(), dtype=np.int64),
        Detections.from_arrow(tables["pool"]),
        extra,
    )
