"""The parking program's counts against the simulator's truth, as the loop goes.

After each round the loop scores the program's count matrices (``raw``, the parked cars
each visit counted; ``counts``, ``ForecastRates``' forecast) against the number of cars
truly parked in each cell at the round's end: the city's parked intervals
(:class:`~skyquery.sim.agents.Agents`, one window per simulated day, as the flights saw
them), each car in the cell of its stall's centre. The score is the mean absolute error
over the *parking cells* (the cells holding a stall's centre), as the scheduling
experiment scores its estimates (:func:`skyquery.experiments.scheduling.mean_abs_error`):
each cell's estimate is the matrix's latest value there, 0 where it has none (a cell
never observed counts as empty).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from skyquery.arrays import FloatArray, IntArray
from skyquery.engine.dataframes.matrix import Matrix
from skyquery.experiments.scheduling.sim import mean_abs_error
from skyquery.geo.grid import Grid
from skyquery.pipeline.loop_truth import CityTruth


def stall_cells(city: CityTruth, grid: Grid) -> IntArray:
    """The grid cell of each stall's centre (``-1`` outside the grid)."""
    xy = np.asarray([s.centroid.coords[0] for s in city.world.plan.spots]).reshape(-1, 2)
    return grid.cell_id(xy[:, 0], xy[:, 1])


def parking_cells(city: CityTruth, grid: Grid) -> IntArray:
    """The cells holding at least one stall's centre, sorted."""
    c = stall_cells(city, grid)
    return np.unique(c[c >= 0])


def true_counts(city: CityTruth, grid: Grid, t_s: float) -> FloatArray:
    """Cars parked in each cell of ``grid`` at ``t_s`` (dense, ``grid.n_cells``)."""
    pk = city.agents(t_s).parked
    on = (pk.t_start <= t_s) & (t_s < pk.t_end)
    cells = stall_cells(city, grid)[pk.spot_id[on]]
    return np.bincount(cells[cells >= 0], minlength=grid.n_cells).astype(np.float64)


def latest_dense(m: Matrix | None, grid: Grid) -> FloatArray:
    """Each cell's latest value in ``m`` (0 where it has none, NaN as 0), on ``grid``."""
    out = np.zeros(grid.n_cells)
    if m is None or len(m) == 0:
        return out
    if m.grid.n_cells != grid.n_cells or m.grid.cell_m != grid.cell_m:
        raise ValueError(f"expected a matrix on the loop's grid ({grid}), got one on {m.grid}")
    order = np.lexsort((np.nan_to_num(m.t, nan=-np.inf), m.cell_id))
    cid = m.cell_id[order]
    last = np.r_[cid[1:] != cid[:-1], True]
    out[cid[last]] = np.nan_to_num(m.value[order][last], nan=0.0)
    return out


def read_matrix(outputs: Path, name: str) -> Matrix | None:
    """``outputs/<name>.parquet`` as a Matrix (None when the program wrote none)."""
    path = outputs / f"{name}.parquet"
    if not path.is_file():
        return None
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    if b"grid" not in (table.schema.metadata or {}):
        return None  # not a matrix (a detections or sequences frame of that name)
    return Matrix.from_arrow(table)


def counts_errors(
    outputs: Path, city: CityTruth, grid: Grid, t_s: float, names: Sequence[str]
) -> dict[str, float]:
    """The mean absolute error, over the parking cells, of each matrix of ``names`` that
    ``outputs`` holds, against the true parked cars at ``t_s``; also ``"truth"``, the
    mean true count there (the error of an estimate of 0 everywhere)."""
    cells = parking_cells(city, grid)
    truth = true_counts(city, grid, t_s)[cells]
    out = {"truth": float(truth.mean()) if len(cells) else 0.0}
    for name in names:
        m = read_matrix(outputs, name)
        if m is None:
            continue
        est = latest_dense(m, grid)[cells]
        out[name] = float(mean_abs_error(est[None, :], truth[None, :])[0])
    return out
