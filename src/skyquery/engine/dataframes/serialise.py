"""Dataframes as bytes (Arrow IPC inside), for the executor's state store.

:func:`dump_frame` / :func:`load_frame` turn one dataframe into bytes and back;
:func:`pack_frames` / :func:`unpack_frames` hold the several output ports of one operator in
one state-store value (each frame prefixed with its length in 8 little-endian bytes).
"""

from __future__ import annotations

import io
import json

import numpy as np
import pyarrow as pa
import pyarrow.ipc

from skyquery.engine.dataframes.detections import Detections
from skyquery.engine.dataframes.frame import Frame
from skyquery.engine.dataframes.matrix import Matrix
from skyquery.engine.dataframes.sequences import Sequences
from skyquery.errors import StoreError


def pack_frames(frames: tuple[Frame, ...]) -> bytes:
    """One state-store value holding a node's output ports."""
    blobs = [dump_frame(f) for f in frames]
    return b"".join(len(b).to_bytes(8, "little") + b for b in blobs)


def unpack_frames(data: bytes, n: int) -> tuple[Frame, ...]:
    """Inverse of :func:`pack_frames` (``n`` ports)."""
    out: list[Frame] = []
    pos = 0
    for _ in range(n):
        size = int.from_bytes(data[pos : pos + 8], "little")
        if size == 0 or pos + 8 + size > len(data):
            raise StoreError(
                f"expected {n} saved engine frames in a state-store value, found {len(out)}"
            )
        out.append(load_frame(data[pos + 8 : pos + 8 + size]))
        pos += 8 + size
    return tuple(out)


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
    if len(f.members) < len(f.detections) or np.any(np.diff(f.members) != 1):
        # Rows over a shared pool: save only their own detections (the same rows).
        f = f[np.arange(len(f))]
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
