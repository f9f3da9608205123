"""The loop's score: the program's count matrices against the true parked cars per cell.

Known answers: the true counts equal a plain count of the parked intervals open at ``t``,
stall by stall; an estimate equal to the truth scores 0, one car too many everywhere
scores 1, and a cell with no row counts as an estimate of 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from skyquery.engine.dataframes.matrix import Matrix
from skyquery.geo.grid import Grid
from skyquery.pipeline.loop_score import (
    counts_errors,
    latest_dense,
    parking_cells,
    read_matrix,
    true_counts,
)
from skyquery.pipeline.loop_truth import DAY_S, CityTruth
from skyquery.sim.world import World, WorldParams

T_S = 1767268800.0 + 3600.0  # 2026-01-01 13:00 UTC


@pytest.fixture(scope="module")
def city() -> tuple[CityTruth, Grid]:
    world = World(WorldParams(seed=0))
    return CityTruth(world, seed=0), Grid.covering(world.bounds_m, 64.0)


def test_true_counts_are_the_open_parked_intervals_stall_by_stall(
    city: tuple[CityTruth, Grid],
) -> None:
    """Each cell's count is the number of parked intervals open at t whose stall's centre
    lies in it (counted one interval at a time)."""
    ct, grid = city
    pk = ct.agents(T_S).parked
    want = np.zeros(grid.n_cells)
    for spot, t0, t1 in zip(pk.spot_id, pk.t_start, pk.t_end, strict=True):
        if t0 <= T_S < t1:
            x, y = ct.world.plan.spots[int(spot)].centroid.coords[0]
            want[int(grid.cell_id([x], [y])[0])] += 1
    got = true_counts(ct, grid, T_S)
    assert got.tolist() == want.tolist()
    assert got.sum() > 100  # a city with parked cars at 13:00
    assert set(np.flatnonzero(got).tolist()) <= set(parking_cells(ct, grid).tolist())


def test_days_differ(city: tuple[CityTruth, Grid]) -> None:
    """Two days at the same hour are not the same day (each day has its own seed)."""
    ct, grid = city
    a, b = true_counts(ct, grid, T_S), true_counts(ct, grid, T_S + DAY_S)
    assert a.shape == b.shape and not np.array_equal(a, b)


def _write(path: Path, m: Matrix) -> None:
    pq.write_table(m.to_arrow(), path)


def test_errors_against_hand_made_estimates(city: tuple[CityTruth, Grid], tmp_path: Path) -> None:
    """``raw`` = the truth but one parking cell without a row: error = that cell's count
    over the parking cells; ``counts`` = the truth + 1 (static): error 1; a matrix the
    program did not write is left out."""
    ct, grid = city
    cells = parking_cells(ct, grid)
    truth = true_counts(ct, grid, T_S)
    gone = int(cells[np.argmax(truth[cells])])
    keep = cells[cells != gone]
    i, j = grid.id_to_ij(keep)
    _write(tmp_path / "raw.parquet", Matrix(grid, i, j, np.full(len(keep), T_S - 60.0),
                                            truth[keep]))  # fmt: skip
    i, j = grid.id_to_ij(cells)
    _write(tmp_path / "counts.parquet", Matrix(grid, i, j, np.full(len(cells), np.nan),
                                               truth[cells] + 1.0, static=True))  # fmt: skip
    got = counts_errors(tmp_path, ct, grid, T_S, ("raw", "counts", "missing"))
    assert set(got) == {"truth", "raw", "counts"}
    assert got["raw"] == pytest.approx(truth[gone] / len(cells))
    assert got["counts"] == pytest.approx(1.0)
    assert got["truth"] == pytest.approx(truth[cells].mean())


def test_latest_row_per_cell_and_what_is_not_a_matrix(tmp_path: Path) -> None:
    """The latest row of a cell wins (NaN as 0); a table without a grid is not a matrix."""
    g = Grid((0.0, 0.0), 10.0, (1, 3))
    m = Matrix(g, np.array([0, 0, 0, 0]), np.array([0, 0, 2, 1]),
               np.array([5.0, 3.0, 1.0, 2.0]), np.array([7.0, 4.0, 2.0, np.nan]))  # fmt: skip
    assert latest_dense(m, g).tolist() == [7.0, 0.0, 2.0]
    assert latest_dense(None, g).tolist() == [0.0, 0.0, 0.0]
    pq.write_table(pa.table({"id": [1, 2]}), tmp_path / "cars.parquet")
    assert read_matrix(tmp_path, "cars") is None
    assert read_matrix(tmp_path, "nothing") is None
    with pytest.raises(ValueError, match="expected a matrix on the loop's grid"):
        latest_dense(m, Grid((0.0, 0.0), 10.0, (2, 2)))
