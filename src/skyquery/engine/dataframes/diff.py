"""Rows across versions of a dataframe: key order, merging sorted runs, and the diff.

A dataframe's key is its ``id`` (detections, sequences) or ``(cell, time)`` (a matrix);
:func:`canonical` puts the rows in key order. :func:`merge_runs` merges frames already in key
order with distinct keys, and :func:`diff` finds the rows of a new version that the previous
one lacks (new or changed), which is how the executor tells each batch's new rows.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from skyquery.engine.dataframes._columns import exact_id
from skyquery.engine.dataframes.detections import Detections
from skyquery.engine.dataframes.frame import Frame
from skyquery.engine.dataframes.matrix import Matrix
from skyquery.engine.dataframes.sequences import Sequences, share_rows
from skyquery.errors import ParamError


def merge_sorted(a: Frame, b: Frame) -> Frame:
    """The rows of two canonical frames with distinct keys, in canonical order."""
    return merge_runs([a, b])


def merge_runs(runs: Sequence[Frame]) -> Frame:
    """The rows of canonical frames (runs) with distinct keys, in canonical order.

    The runs are already in key order, so a stable sort of their keys is a merge (timsort
    finds the runs). Detection ids of a flight form one contiguous block, so the merged
    order is a few contiguous slices of the runs, which are copied as slices rather than
    gathered row by row. A sequence frame is reordered without copying its pool again.
    """
    runs = [r for r in runs if len(r)] or list(runs[:1])
    if len(runs) == 1:
        return runs[0]
    first = runs[0]
    if isinstance(first, Matrix):
        return Matrix.concat([r for r in runs if isinstance(r, Matrix)]).sorted()
    ids = np.concatenate([r.id for r in runs if not isinstance(r, Matrix)])
    if np.all(ids[1:] > ids[:-1]):
        return _concat_all(list(runs))
    order = np.argsort(ids, kind="stable")
    if isinstance(first, Sequences):
        both = _concat_all(list(runs))
        if not isinstance(both, Sequences):
            raise ParamError(f"cannot merge {type(both).__name__} runs as sequences")
        return share_rows(both, order)
    bounds = np.cumsum([0] + [len(r) for r in runs])
    is_start = np.zeros(len(ids) + 1, bool)
    is_start[bounds] = True
    cut = (np.diff(order) != 1) | is_start[order[1:]]
    cuts = np.flatnonzero(cut) + 1
    starts, ends = np.append(0, cuts), np.append(cuts, len(order))
    pieces: list[Frame] = []
    for s0, e0 in zip(order[starts].tolist(), (order[ends - 1] + 1).tolist(), strict=True):
        k = int(np.searchsorted(bounds, s0, "right")) - 1
        pieces.append(runs[k][s0 - bounds[k] : e0 - bounds[k]])
    return _concat_all(pieces)


def _concat_all(parts: list[Frame]) -> Frame:
    if len(parts) == 1:
        return parts[0]
    if all(isinstance(p, Detections) for p in parts):
        return Detections.concat([p for p in parts if isinstance(p, Detections)])
    if all(isinstance(p, Sequences) for p in parts):
        return Sequences.concat([p for p in parts if isinstance(p, Sequences)])
    raise ParamError(f"cannot append {type(parts[1]).__name__} to {type(parts[0]).__name__}")


def canonical(f: Frame) -> Frame:
    """The frame's rows in key order: by id, or by (cell, time) for a matrix."""
    if isinstance(f, Matrix):
        return f.sorted()
    if len(f) < 2 or bool(np.all(f.id[1:] > f.id[:-1])):
        return f
    order = np.argsort(f.id, kind="stable")
    if isinstance(f, Sequences):
        # Over the same pool: gathering the pool would copy every detection again.
        return share_rows(f, order)
    return f[order]


def _row_keys(f: Frame) -> npt.NDArray[np.float64]:
    """What identifies a row (and its version), as an ``(n, k)`` float array."""
    if isinstance(f, Detections):
        return exact_id(f.id)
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
    if isinstance(cur, Sequences):
        return share_rows(cur, np.flatnonzero(is_new)), bool(kept.all())
    return cur[is_new], bool(kept.all())
