"""Join ((S, M) → S): sequences with a detection where and when the matrix is non-zero."""

from __future__ import annotations

from typing import Any

import numpy as np

from skyquery.arrays import FloatArray, IntArray
from skyquery.engine.dataframes import Matrix, Sequences
from skyquery.engine.registry import NoParams, Operator, operator


def value_at(m: Matrix, cell: IntArray, t: FloatArray) -> FloatArray:
    """The matrix value at each (cell, time): NaN where the cell has no row.

    A static matrix holds at all times. In a time-varying one, a query takes the
    observation of its cell nearest in time (ties go to the earlier one).
    """
    n = len(cell)
    out = np.full(n, np.nan)
    if len(m) == 0 or n == 0:
        return out
    mc = m.cell_id
    valid = cell >= 0
    if m.static:
        dense = np.full(m.grid.n_cells, np.nan)
        dense[mc] = m.value
        out[valid] = dense[cell[valid]]
        return out
    # Merge the matrix rows (kind 0) and the queries (kind 1) in (cell, t) order; each
    # query looks at the nearest matrix row before and after it in the same cell.
    k = len(m)
    all_cell = np.concatenate([mc, cell])
    all_t = np.concatenate([m.t, t])
    kind = np.concatenate([np.zeros(k, np.int64), np.ones(n, np.int64)])
    order = np.lexsort((kind, all_t, all_cell))
    pos = np.arange(len(order))
    is_m = kind[order] == 0
    prev = np.maximum.accumulate(np.where(is_m, pos, -1))
    nxt = np.minimum.accumulate(np.where(is_m, pos, len(order))[::-1])[::-1]
    q = np.flatnonzero(~is_m)
    qi = order[q] - k
    pc, nc = prev[q], nxt[q]
    s_cell = all_cell[order]
    s_t = all_t[order]
    p_ok = (pc >= 0) & (s_cell[np.maximum(pc, 0)] == s_cell[q])
    n_ok = (nc < len(order)) & (s_cell[np.minimum(nc, len(order) - 1)] == s_cell[q])
    dp = np.where(p_ok, s_t[q] - s_t[np.maximum(pc, 0)], np.inf)
    dn = np.where(n_ok, s_t[np.minimum(nc, len(order) - 1)] - s_t[q], np.inf)
    take = np.where(dp <= dn, pc, nc)
    has = p_ok | n_ok
    vals = m.value[order[np.clip(take, 0, len(order) - 1)]]
    out[qi[has]] = vals[has]
    out[~valid] = np.nan
    return out


@operator("Join")
class Join(Operator[NoParams]):
    """Keep the sequences with a detection in a cell, at a time, where the matrix is non-zero.

    A detection lies in the cell of its box centre. A static matrix (``Import``, ``Thin``,
    ``Aggregate``) holds at all times; in a time-varying matrix the detection takes the
    cell's observation nearest in time. Cells without a row never match.

    Example: ``hazards = Join(stopped, cycling_lanes)``.
    """

    inputs = (Sequences, Matrix)
    output = Sequences

    def run(self, ctx: Any, seqs: Sequences, m: Matrix) -> Sequences:
        """The sequences of ``seqs`` that intersect the non-zero part of ``m``."""
        d = seqs.detections
        mem = seqs.members
        x, y = 0.5 * (d.xmin_m[mem] + d.xmax_m[mem]), 0.5 * (d.ymin_m[mem] + d.ymax_m[mem])
        cell = m.grid.cell_id(x, y)
        v = value_at(m, cell, d.t[mem])
        hit = ~np.isnan(v) & (v != 0)
        keep = np.bincount(seqs.sequence_of_member[hit], minlength=len(seqs)) > 0
        return seqs[keep]
