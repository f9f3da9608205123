"""Parking occupancy: loader (forward-fill, join by place id, clipping, glitches), arrivals,
the city."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from skyquery.errors import ParamError, ParkingDataError
from skyquery.experiments.scheduling.parking import OccupancySeries, load_occupancy, remove_glitches
from skyquery.experiments.scheduling.parking_city import ParkingCity, ParkingCityParams

HOUR = 3600.0


def _ts(text: str) -> float:
    return datetime.fromisoformat(text).replace(tzinfo=UTC).timestamp()


@pytest.fixture(scope="module")
def tiny(test_data: Path) -> OccupancySeries:
    """The two hand-made days, hourly."""
    return load_occupancy(test_data / "parking_two_days", step_s=HOUR)


def test_tiny_axis_ids_and_capacities(tiny: OccupancySeries) -> None:
    """Two days hourly from midnight UTC; ids joined across days; num_all or max free."""
    assert tiny.t0_s == _ts("2021-03-01T00:00:00")
    assert tiny.n_times == 48
    assert tiny.place_ids.tolist() == ["A", "B", "C"]
    assert tiny.capacity.tolist() == [10, 20, 7]  # C has no num_all: its most free spaces
    assert tiny.capacity_known.tolist() == [True, True, False]


def test_forward_fill_and_clipping(tiny: OccupancySeries) -> None:
    """Empty cells and absent columns keep the last reading; occupancy clips to [0, cap]."""
    a, b, c = tiny.occupancy
    # A: free 4 at 00:00 -> 6 cars, kept through the empty cell at 00:30 and to 02:00.
    assert a[:3].tolist() == [6, 6, 6]
    # 12 free of 10 at 02:10 -> clipped to 0 cars from the 03:00 sample on.
    assert a[3] == 0 and a[23] == 0
    # Day 2 has A in another column position; 3 free at 23:50 -> 7 cars, then 8 free -> 2.
    assert a[24:29].tolist() == [7, 7, 7, 7, 7] and a[29] == 2 and a[47] == 2
    # B: nothing before 00:30, so unknown at 00:00; 15 free -> 5 cars.
    assert np.isnan(b[0]) and b[1] == 5
    # -1 free at 23:50 would be 21 of 20 cars: clipped to 20, and kept through day 2,
    # where B's column is absent.
    assert b[24] == 20 and b[47] == 20
    # C first appears on day 2 at 01:00.
    assert np.isnan(c[:25]).all() and c[25] == 0 and c[29] == 5


def test_coverage_and_arrivals(tiny: OccupancySeries) -> None:
    """Coverage counts the samples with a value; arrivals are the positive increments."""
    assert tiny.coverage.tolist() == [1.0, 47 / 48, 23 / 48]
    arr = tiny.arrivals()
    assert arr.sum(axis=1).tolist() == [7.0, 15.0, 5.0]
    assert arr[0, 24] == 7 and arr[1, 24] == 15 and arr[2, 29] == 5


def test_index_at_uses_the_last_sample_at_or_before(tiny: OccupancySeries) -> None:
    """t between samples maps to the earlier one; times off the axis clip to its ends."""
    t0 = tiny.t0_s
    assert tiny.index_at([t0 - 10, t0, t0 + 3599, t0 + 3600, t0 + 1e9]).tolist() == [
        0,
        0,
        0,
        1,
        47,
    ]


def test_city_sums_lots_into_cells(tiny: OccupancySeries) -> None:
    """One lot per cell: counts, open flags and totals match the hand-filled series."""
    city = ParkingCity.from_series(
        tiny, ParkingCityParams(side_cells=2, parking_fraction=0.75, bands=1, seed=3)
    )
    assert city.grid.shape == (2, 2) and city.grid.bounds_m == (-512.0, -512.0, 512.0, 512.0)
    assert len(city.parking_cells) == 3 and len(set(city.lot_cell.tolist())) == 3
    a, b, c = city.lot_cell.tolist()
    assert city.capacity[[a, b, c]].tolist() == [10, 20, 7] and city.capacity.sum() == 37
    t30 = tiny.t0_s + 30 * HOUR  # day 2, 06:00 UTC: A 2 cars, B 20, C 5
    assert city.counts(t30)[[a, b, c]].tolist() == [2, 20, 5]
    assert city.open(t30)[[a, b, c]].tolist() == [True, False, False]
    empty = ({0, 1, 2, 3} - {a, b, c}).pop()
    assert city.values("counts", t30)[empty] == 0 and not city.open(t30)[empty]
    # B's unknown first sample takes its mean at local 01:00 on weekdays (20), so the
    # drop to 5 is no arrival; C's unknown day-1 hours take day 2's values (0 then 5).
    assert city.counts(tiny.t0_s)[[a, b, c]].tolist() == [6, 20, 0]
    assert city.total(tiny.t0_s + 47 * HOUR)[[a, b, c]].tolist() == [7, 15, 10]
    assert city.value("total", c, tiny.t0_s + 5 * HOUR) == 5


def test_city_spreads_bands_over_distances() -> None:
    """Every block of cells ordered by distance from the depot holds each band once."""
    rng = np.random.default_rng(0)
    n, T = 40, 96 * 7
    # Lots whose day-to-day noise grows with their index: a known predictability order.
    base = 50 + 40 * np.sin(np.arange(T) * 2 * np.pi / 96)
    occ = base[None, :] + rng.normal(0, 1, (n, T)) * np.arange(n)[:, None] * 0.5
    series = OccupancySeries(
        np.array([f"p{i:02d}" for i in range(n)]),
        np.full(n, 100),
        np.ones(n, bool),
        _ts("2021-03-01T00:00:00"),
        900.0,
        np.clip(occ, 0, 100).astype(np.float32),
    )
    p = ParkingCityParams(side_cells=6, parking_fraction=16 / 36, bands=4, seed=1)
    city = ParkingCity.from_series(series, p)
    cells = city.parking_cells
    x, y = city.grid.id_centre_m(cells)
    order = cells[np.lexsort((cells, np.hypot(x, y)))]
    for block in order.reshape(-1, 4):
        assert sorted(city.band[block].tolist()) == [0, 1, 2, 3]
    # Band 0 holds the ten quietest lots, band 3 the ten noisiest.
    band_of_lot = city.band[city.lot_cell]
    assert band_of_lot.tolist() == sorted(band_of_lot.tolist())


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"cell_m": 0.0}, "cell_m must be a finite number > 0, got 0.0"),
        ({"side_cells": 0}, "side_cells must be an integer >= 1, got 0"),
        ({"parking_fraction": 1.5}, r"parking_fraction must be in \(0, 1\], got 1.5"),
        ({"bands": 0}, "bands must be an integer >= 1, got 0"),
        ({"seed": -1}, "seed must be a non-negative integer, got -1"),
    ],
)
def test_city_params_are_checked(kwargs: dict[str, float], match: str) -> None:
    """Bad city parameters are rejected with what was expected."""
    with pytest.raises(ParamError, match=match):
        ParkingCityParams(**kwargs)  # type: ignore[arg-type]


def test_city_needs_enough_lots(tiny: OccupancySeries) -> None:
    """More parking cells than lots is an error naming both numbers."""
    with pytest.raises(ParamError, match="expected at least 288 lots for 288 parking cells, got 3"):
        ParkingCity.from_series(tiny)


@pytest.mark.parametrize(
    ("folder", "error", "match"),
    [
        ("parking_bad_value", ParkingDataError, r"column 'A' of .*2021-03-01.csv, got 'full'"),
        (
            "parking_missing",
            ParkingDataError,
            "expected a parking data folder at .*parking_missing",
        ),
        ("parking_two_days/csv_2021-03", ParkingDataError, "expected daily CSV files under"),
    ],
)
def test_loader_errors(test_data: Path, folder: str, error: type[Exception], match: str) -> None:
    """Missing folders, folders without day files and non-numeric counts are clear errors."""
    with pytest.raises(error, match=match):
        load_occupancy(test_data / folder)


def test_loader_cache_round_trip(test_data: Path, tmp_path: Path) -> None:
    """A cached load equals a fresh one, and the second load reads the .npz."""
    fresh = load_occupancy(test_data / "parking_two_days", step_s=HOUR, cache_dir=tmp_path)
    (npz,) = tmp_path.glob("parking_*.npz")
    again = load_occupancy(test_data / "parking_two_days", step_s=HOUR, cache_dir=tmp_path)
    assert again.place_ids.tolist() == fresh.place_ids.tolist()
    assert np.array_equal(again.occupancy, fresh.occupancy, equal_nan=True)
    assert npz.stat().st_size > 0


NAN = float("nan")


@pytest.mark.parametrize(
    ("series", "cleaned", "n_fixed"),
    [
        # One sample to 60 % above both neighbours: a glitch, replaced by the reading before.
        ([20, 20, 80, 22, 22], [20, 20, 20, 22, 22], 1),
        # 30 % is a glitch only when it reads exactly full; 30 cars short of full stays.
        ([50, 50, 100, 50, 50], [50, 50, 50, 50, 50], 1),
        ([20, 20, 50, 20, 20], [20, 20, 50, 20, 20], 0),
        # A drop to exactly empty and back, two samples long.
        ([70, 70, 0, 0, 68], [70, 70, 70, 70, 68], 2),
        # Three samples is a real spell, and a step that stays is a change of level.
        ([10, 90, 90, 90, 10, 10], [10, 90, 90, 90, 10, 10], 0),
        ([10, 10, 90, 90, 90], [10, 10, 90, 90, 90], 0),
        # The valley between a spike and a plateau is not fixed before the spike is.
        ([10, 10, 100, 10, 70, 70, 10], [10] * 7, 3),
        # Unknown samples take no part; the first and last samples have one neighbour only.
        ([90, NAN, 10, 90, 90], [90, NAN, 10, 90, 90], 0),
        ([10, 90, 90, 90, 10], [10, 90, 90, 90, 10], 0),
        ([90, 10, 10, 10, 10], [90, 10, 10, 10, 10], 0),
    ],
)
def test_glitches_by_hand(series: list[float], cleaned: list[float], n_fixed: int) -> None:
    """Short excursions over half the capacity (a fifth to full or empty) are glitches."""
    occ, n = remove_glitches([series], [100])
    assert np.array_equal(occ[0], np.asarray(cleaned, np.float32), equal_nan=True)
    assert n == n_fixed


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"occupancy": [[1.0, 2.0]], "capacity": [5, 6]}, "one capacity per place"),
        ({"max_run": 0}, "max_run must be an int >= 1, got 0"),
        ({"full_jump_frac": 0.6}, "expected 0 < full_jump_frac <= jump_frac, got 0.6, 0.5"),
    ],
)
def test_glitch_params_are_checked(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {"occupancy": [[1.0, 2.0, 3.0]], "capacity": [5], **kwargs}
    with pytest.raises(ParamError, match=match):
        remove_glitches(**args)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def germany(shared_data: Path) -> OccupancySeries:
    """All 61 days of the real data, 15-minute steps."""
    return load_occupancy(shared_data / "parking" / "germany_2021")


def test_real_values_read_by_hand(germany: OccupancySeries) -> None:
    """Adalbertsteinweg (605 spaces), 15 March: 06:55:01 reads 438 free, 07:10:02 411."""
    i = int(np.flatnonzero(germany.place_ids == "apag-parken-Aachen-Parkhaus-Adalbertsteinweg")[0])
    assert germany.capacity[i] == 605 and germany.capacity_known[i]
    k = germany.index_at(_ts("2021-03-15T07:00:00"))
    # The 07:00 sample holds the 06:55:01 reading (07:00:01 comes a second later).
    assert germany.occupancy[i, k] == 605 - 438
    assert germany.occupancy[i, k + 1] == 605 - 411


def test_real_glitch_is_removed(germany: OccupancySeries) -> None:
    """3 March 2021, 12:45 UTC: the Braunschweig feed read every garage full for one sample
    (Schloss, 1250 spaces: 352, 1250, 351 cars); the loader keeps 352 there."""
    i = int(np.flatnonzero(germany.place_ids == "braunschweig-parken-Parkhaus-Schloss")[0])
    assert germany.capacity[i] == 1250
    k = germany.index_at(_ts("2021-03-03T12:45:00"))
    assert germany.occupancy[i, k - 1 : k + 2].tolist() == [352, 352, 351]


def test_real_march_coverage(germany: OccupancySeries) -> None:
    """61 days; 518 places with a capacity have over 90 % coverage in March."""
    assert germany.n_times == 61 * 96
    march = germany.window(_ts("2021-03-01T00:00:00"), _ts("2021-04-01T00:00:00"))
    assert march.n_times == 31 * 96
    assert int((march.coverage > 0.9).sum()) == 518


def test_real_city_is_the_papers_size(germany: OccupancySeries) -> None:
    """24 x 512 m cells (151 km²), 288 parking cells holding all well-covered lots."""
    lots = germany[germany.coverage > 0.9]
    city = ParkingCity.from_series(lots)
    assert city.grid.shape == (24, 24)
    assert round(city.grid.n_cells * city.grid.cell_area_m2 / 1e6, 1) == 151.0
    assert len(city.parking_cells) == 288
    assert city.capacity.sum() == lots.capacity.sum()
    assert len(np.unique(city.lot_cell)) == 288


def _lots(n: int, seed: int = 0) -> OccupancySeries:
    """``n`` lots of capacity 10 * (index + 1), a week at 15 min, noise growing with index."""
    rng = np.random.default_rng(seed)
    T = 96 * 7
    cap = 10 * (np.arange(n) + 1)
    occ = cap[:, None] * (0.5 + 0.4 * np.sin(np.arange(T) * 2 * np.pi / 96))[None, :]
    occ = occ + rng.normal(0, 1, (n, T)) * np.arange(n)[:, None]
    return OccupancySeries(
        np.array([f"p{i:02d}" for i in range(n)]),
        cap,
        np.ones(n, bool),
        _ts("2021-03-01T00:00:00"),
        900.0,
        np.clip(occ, 0, cap[:, None]).astype(np.float32),
    )


def test_clustered_deal_puts_the_fullest_cells_downtown() -> None:
    """Clustered: 1-4 lots per cell, every lot dealt once, lot count falling with distance."""
    series = _lots(30)
    city = ParkingCity.from_series(series, ParkingCityParams(side_cells=8, deal="clustered"))
    cells = city.parking_cells
    lots = np.bincount(city.lot_cell, minlength=city.grid.n_cells)
    assert lots.sum() == 30 and set(lots[cells].tolist()) <= {1, 2, 3, 4}
    assert (lots[cells] >= 1).all() and lots[lots > 0].size == len(cells)
    # Capacities are the sums of the cells' lots.
    np.testing.assert_array_equal(city.capacity, np.bincount(city.lot_cell, series.capacity, 64))
    # The parking cells are the nearest the depot, and a fuller cell is never farther out.
    r = np.hypot(*city.grid.id_centre_m(np.arange(64)))
    assert r[cells].max() <= r[lots == 0].min()
    by_r = cells[np.argsort(r[cells], kind="stable")]
    rises = np.diff(lots[by_r]) > 0  # more lots farther out: only between equal distances
    assert np.all(np.diff(r[by_r])[rises] == 0)
    assert sorted(np.unique(city.band[cells]).tolist()) == [0, 1, 2, 3]


def test_clustered_deal_sizes_follow_the_measured_distribution() -> None:
    """600 lots: about 69 % single-lot cells, as in the measured 39 of 57, mean 1.47 lots."""
    from skyquery.experiments.scheduling.parking_city import LOTS_PER_CELL

    assert sum(k * v for k, v in LOTS_PER_CELL.items()) == 84  # the 84 geolocated lots
    assert sum(LOTS_PER_CELL.values()) == 57  # in 57 occupied 512 m cells
    series = _lots(600)
    p = ParkingCityParams(side_cells=24, deal="clustered", seed=2)
    city = ParkingCity.from_series(series, p)
    lots = np.bincount(city.lot_cell)[city.parking_cells]
    assert 0.62 <= (lots == 1).mean() <= 0.76
    assert 600 / 1.62 <= len(city.parking_cells) <= 600 / 1.32


def test_clustered_deal_needs_room_and_a_known_name() -> None:
    """More lots than cells can hold, or an unknown deal, is an error saying so."""
    with pytest.raises(ParamError, match="expected the 30 lots to fit in 4 cells, they need"):
        ParkingCity.from_series(_lots(30), ParkingCityParams(side_cells=2, deal="clustered"))
    with pytest.raises(ParamError, match=r"deal must be one of \['bands', 'clustered'\], got 'x'"):
        ParkingCityParams(deal="x")
