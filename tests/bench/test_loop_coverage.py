"""bench/loop.py's visit coverage: the share of a visited cell's parked cars counted.

Known answers from the simulator's truth: a ``raw`` matrix that holds each visited parking
cell's true count gives 1, half of it gives 0.5; rows outside a round, in a cell without
stalls, or in a resumed round (no start time) are not visits.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from skyquery.engine.dataframes.matrix import Matrix
from skyquery.fleet.clock import DEFAULT_START_S
from skyquery.geo.grid import Grid
from skyquery.pipeline.loop_score import parking_cells, true_counts
from skyquery.pipeline.loop_truth import CityTruth
from skyquery.sim.world import World, WorldParams

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import loop as bench_loop

T1 = DEFAULT_START_S + 4 * 3600.0  # 16:00 on the loop's first day


@pytest.fixture(scope="module")
def truth() -> tuple[Grid, np.ndarray, np.ndarray]:
    """The loop's grid, five parking cells with cars at T1, and the true counts there."""
    world = World(WorldParams(seed=0))
    city = CityTruth(world, 0)
    grid = Grid.covering(world.bounds_m, bench_loop.PARKING_CELL_M)
    counts = true_counts(city, grid, T1)
    cells = [c for c in parking_cells(city, grid).tolist() if counts[c] > 0][:5]
    assert len(cells) == 5
    return grid, np.asarray(cells), counts[cells]


def _write_raw(folder: Path, grid: Grid, cells: np.ndarray, t: np.ndarray, v: np.ndarray) -> None:
    out = folder / "loop" / "outputs"
    out.mkdir(parents=True)
    i, j = np.divmod(cells.astype(np.int64), grid.n_cols)
    pq.write_table(Matrix(grid, i, j, t.astype(float), v.astype(float)).to_arrow(),
                   out / "raw.parquet")  # fmt: skip


def _state(*rounds: tuple[float | None, float]) -> dict[str, Any]:
    return {"rounds": [{"t0_s": a, "t1_s": b} for a, b in rounds]}


def test_true_counts_give_one_and_half_of_them_half(
    truth: tuple[Grid, np.ndarray, np.ndarray], tmp_path: Path
) -> None:
    grid, cells, n = truth
    t = np.full(len(cells), T1 - 300.0)
    _write_raw(tmp_path / "full", grid, cells, t, n)
    _write_raw(tmp_path / "half", grid, cells, t, n / 2)
    st = _state((T1 - 900.0, T1))
    full = bench_loop.visit_coverage(tmp_path / "full", st)
    half = bench_loop.visit_coverage(tmp_path / "half", st)
    assert full == {"cell_visits": 5, "counted": n.sum(), "truth": n.sum(), "ratio": 1.0}
    assert half["cell_visits"] == 5 and half["ratio"] == pytest.approx(0.5)


def test_rows_outside_a_round_or_a_parking_cell_are_not_visits(
    truth: tuple[Grid, np.ndarray, np.ndarray], tmp_path: Path
) -> None:
    grid, cells, n = truth
    world = World(WorldParams(seed=0))
    stalls = set(parking_cells(CityTruth(world, 0), grid).tolist())
    empty = next(c for c in range(grid.n_cells) if c not in stalls)
    # Two counted rows in the round; one before it; one in a cell with no stalls.
    all_cells = np.array([cells[0], cells[1], cells[2], empty])
    t = np.array([T1 - 300.0, T1 - 200.0, T1 - 5000.0, T1 - 300.0])
    v = np.array([n[0], n[1], 99.0, 7.0])
    _write_raw(tmp_path / "f", grid, all_cells, t, v)
    got = bench_loop.visit_coverage(tmp_path / "f", _state((T1 - 900.0, T1), (None, T1)))
    assert got["cell_visits"] == 2
    assert got["counted"] == n[0] + n[1] == got["truth"]
