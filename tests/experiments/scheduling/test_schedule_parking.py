"""The ParkingCity adapter: the real parking replay as the simulation's ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.experiments.scheduling import GroundTruth, SeriesTruth, from_parking_city
from skyquery.geo.grid import Grid


class _Series:
    """A stand-in with the series attributes the adapter reads."""

    grid = Grid((-512.0, -512.0), 512.0, (2, 2))
    cell_ids = np.array([0, 3])
    capacity = np.array([10.0, 20.0])
    times_s = np.array([0.0, 300.0, 600.0])
    occupancy = np.array([[1.0, 4.0], [3.0, 2.0], [2.0, 9.0]])


def test_adapter_wraps_series_and_centres_the_depot() -> None:
    """Series attributes become a SeriesTruth with the depot at the grid's centre."""
    truth = from_parking_city(_Series())
    assert isinstance(truth, SeriesTruth) and isinstance(truth, GroundTruth)
    assert truth.depot_xy_m == (0.0, 0.0)
    assert truth.value([0, 3, 1], 450.0).tolist() == [3.0, 2.0, 0.0]
    assert truth.new_cars([0, 3], 0.0, 600.0).tolist() == [2.0, 7.0]


def test_adapter_names_missing_attributes() -> None:
    """An object without the series says which attributes it lacks."""
    with pytest.raises(ParamError, match="got one without capacity, times_s, occupancy"):
        from_parking_city(type("C", (), {"grid": _Series.grid, "cell_ids": [0]})())


def test_parking_city_is_a_ground_truth(shared_data: Path) -> None:
    """The real replay: about 24 x 24 cells of 512 m, counts within capacity."""
    from skyquery.experiments.scheduling.cities import load_city

    truth = load_city("parking", data_dir=shared_data / "parking" / "germany_2021")
    assert truth.grid.cell_m == 512.0
    assert 20 <= truth.grid.n_rows <= 28 and 20 <= truth.grid.n_cols <= 28
    assert truth.end_s - truth.start_s > 7 * 86400
    v = truth.value(truth.cell_ids, truth.start_s + 3 * 86400)
    assert (v >= 0).all() and (v <= truth.capacity + 1e-9).all()
