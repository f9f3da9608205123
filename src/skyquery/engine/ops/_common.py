"""Helpers that several operator families share: grids, cell lookups, runs, sequence rows."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from skyquery.arrays import FloatArray, IntArray
from skyquery.engine.dataframes import Footprints, Sequences, share_rows
from skyquery.geo.grid import Grid


def grid_for(ctx: Any, cell_m: float) -> Grid:
    """The project grid of ``cell_m`` cells: it covers ``ctx.bounds_m`` from its south-west."""
    return Grid.covering(ctx.bounds_m, float(cell_m))


def frame_cells(foot: Footprints, grid: Grid) -> tuple[IntArray, IntArray]:
    """Every (frame row, cell id) such that the cell's centre lies in the frame's footprint.

    Candidate cells come from each footprint's bounding box, all frames at once; one
    vectorised point-in-polygon test keeps the covered ones.
    """
    n = len(foot)
    if n == 0:
        e = np.zeros(0, np.int64)
        return e, e.copy()
    b = shapely.bounds(foot.polygon)  # (n, 4)
    x0, y0 = grid.origin_m
    c = grid.cell_m
    j0 = np.clip(np.ceil((b[:, 0] - x0) / c - 0.5).astype(np.int64), 0, grid.n_cols)
    j1 = np.clip(np.floor((b[:, 2] - x0) / c - 0.5).astype(np.int64), -1, grid.n_cols - 1)
    i0 = np.clip(np.ceil((b[:, 1] - y0) / c - 0.5).astype(np.int64), 0, grid.n_rows)
    i1 = np.clip(np.floor((b[:, 3] - y0) / c - 0.5).astype(np.int64), -1, grid.n_rows - 1)
    nj = np.maximum(j1 - j0 + 1, 0)
    ni = np.maximum(i1 - i0 + 1, 0)
    count = ni * nj
    frame = np.repeat(np.arange(n, dtype=np.int64), count)
    if len(frame) == 0:
        e = np.zeros(0, np.int64)
        return e, e.copy()
    k = np.arange(len(frame)) - np.repeat(np.cumsum(count) - count, count)
    nj_r = nj[frame]
    ii = i0[frame] + k // nj_r
    jj = j0[frame] + k % nj_r
    cx = x0 + (jj + 0.5) * c
    cy = y0 + (ii + 0.5) * c
    inside = shapely.intersects_xy(foot.polygon[frame], cx, cy)
    return frame[inside], (ii * grid.n_cols + jj)[inside]


def detection_cells(x_m: FloatArray, y_m: FloatArray, grid: Grid) -> IntArray:
    """Cell id of each point (-1 outside the grid)."""
    return grid.cell_id(x_m, y_m)


def group_starts(sorted_keys: npt.NDArray[Any]) -> npt.NDArray[np.bool_]:
    """True where a sorted key array starts a new run of equal values."""
    out = np.ones(len(sorted_keys), dtype=np.bool_)
    if len(sorted_keys) > 1:
        out[1:] = sorted_keys[1:] != sorted_keys[:-1]
    return out


def flight_codes(flight_id: npt.NDArray[Any]) -> tuple[IntArray, list[str]]:
    """A small integer per row for its flight (in order of first appearance), and the names.

    Rows of one flight usually come together, so only the first row of each run of equal
    names is looked up: no Python loop over rows.
    """
    n = len(flight_id)
    if n == 0:
        return np.zeros(0, np.int64), []
    starts = np.flatnonzero(group_starts(flight_id))
    heads = flight_id[starts].tolist()
    names = list(dict.fromkeys(heads))
    index = {f: k for k, f in enumerate(names)}
    run_code = np.asarray([index[f] for f in heads], dtype=np.int64)
    return np.repeat(run_code, np.diff(np.append(starts, n))), names


#: Least fraction of a pool that selected sequences must hold to keep it uncompacted.
SHARE_POOL_FRACTION = 0.8


def take_rows(seqs: Sequences, rows: IntArray) -> Sequences:
    """Sequences ``rows`` (row numbers, in the order wanted) of ``seqs``.

    When the kept sequences hold at least :data:`SHARE_POOL_FRACTION` of the pool, they
    keep the same pool (only the CSR arrays are gathered: copying a pool of a million
    detections to drop a few percent of it costs more than it saves); otherwise the pool
    is compacted, as ``seqs[rows]`` does. The rows, as
    :meth:`~skyquery.engine.dataframes.Sequences.to_arrow` shows them, are the same either way.
    """
    lengths = seqs.length[rows]
    if int(lengths.sum()) < SHARE_POOL_FRACTION * len(seqs.detections):
        return seqs[rows]
    return share_rows(seqs, rows)
