"""bench/engine.py: the digest behind "one batch equals flight by flight" sees what the
engine's own equality tests see (values, NaN equal to NaN), not how the columns are laid out."""

from __future__ import annotations

import hashlib
import importlib.util
from pathlib import Path
from types import ModuleType

import numpy as np
import pyarrow as pa

from skyquery.engine.dataframes import Detections, Sequences
from skyquery.engine.ops.detection import detection_ids

ROOT = Path(__file__).resolve().parents[2]


def _engine_bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("_bench_engine", ROOT / "bench" / "engine.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


BENCH = _engine_bench()


def _pool(t: list[float], fid: str = "f", x0: float = 0.0) -> Detections:
    n = len(t)
    return Detections.from_columns(
        id=detection_ids(fid, n), flight_id=fid, frame_idx=np.arange(n), t=t,
        x_m=x0 + np.arange(n, dtype=float), y_m=0.0, length_m=1.0, width_m=1.0,
    )  # fmt: skip


def test_equal_frames_have_equal_digests_and_a_changed_value_does_not() -> None:
    a, b = _pool([0.0, 1.0, 2.0]), _pool([0.0, 1.0, 2.0])
    assert BENCH._digest(a) == BENCH._digest(b)
    assert BENCH._digest(a) != BENCH._digest(_pool([0.0, 1.0, 2.5]))
    assert BENCH._digest(a) != BENCH._digest(_pool([0.0, 1.0, 2.0], fid="g"))
    assert BENCH._digest(a) != BENCH._digest(_pool([0.0, 1.0]))


def test_sequences_digest_sees_membership() -> None:
    pool = _pool([0.0, 1.0, 2.0, 3.0])
    one = Sequences.from_labels(np.array([7, 7, 8, 8]), np.arange(4), pool)
    same = Sequences.from_labels(np.array([7, 7, 8, 8]), np.arange(4), _pool([0.0, 1.0, 2.0, 3.0]))
    other = Sequences.from_labels(np.array([7, 8, 8, 8]), np.arange(4), pool)
    assert BENCH._digest(one) == BENCH._digest(same)
    assert BENCH._digest(one) != BENCH._digest(other)


def _hash(a: pa.Array) -> str:
    h = hashlib.sha256()
    BENCH._hash_array(h, a)
    return h.hexdigest()


def test_array_hash_ignores_layout_and_nan_bits_but_not_values() -> None:
    nan2 = np.frombuffer(np.uint64(0x7FF8000000000001).tobytes(), np.float64)[0]
    assert _hash(pa.array([1.0, np.nan, 0.0])) == _hash(pa.array([1.0, nan2, -0.0]))
    assert _hash(pa.array([1.0, np.nan])) != _hash(pa.array([1.0, 2.0]))
    words = pa.array(["x", "ab", "ab", "cde"])
    assert _hash(words.slice(1, 2)) == _hash(pa.array(["ab", "ab"]))
    assert _hash(pa.array(["ab", "c"])) != _hash(pa.array(["a", "bc"]))
    lists = pa.array([[1, 2], [3], [4, 5, 6]])
    assert _hash(lists.slice(1)) == _hash(pa.array([[3], [4, 5, 6]]))
    assert _hash(pa.array([[1, 2], [3]])) != _hash(pa.array([[1], [2, 3]]))
    assert _hash(pa.array([1, None, 3])) != _hash(pa.array([1, 0, 3]))
