"""The scheduling simulation's city: real parking lots laid out on a 512 m grid.

:class:`ParkingCity` assigns the real lots' occupancy series
(:mod:`skyquery.experiments.scheduling.parking`) to parking cells of a ~150 km² city so
that every distance from the depot holds lots of every predictability band, and answers
"the true value of cell c at time t" in O(1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from skyquery.arrays import BoolArray, FloatArray, IntArray
from skyquery.arrays import Float32Array as F32Array
from skyquery.errors import ParamError
from skyquery.experiments.scheduling.program import OBJECTIVES
from skyquery.geo.grid import Grid

if TYPE_CHECKING:
    from skyquery.experiments.scheduling.parking import OccupancySeries


#: How lots are dealt to cells (see :meth:`ParkingCity.from_series`).
DEALS: tuple[str, ...] = ("bands", "clustered")
#: Lots per occupied 512 m cell, measured on the data's own geolocated car parks: the 84
#: lots of Braunschweig, Bremen, Aachen and Dresden with coordinates in ``meta-data.csv``
#: fall into 57 occupied cells of a 512 m grid, 39 holding one lot, 11 two, 5 three and 2
#: four (docs/scheduling.md, "The city").
LOTS_PER_CELL: dict[int, int] = {1: 39, 2: 11, 3: 5, 4: 2}


@dataclass(frozen=True)
class ParkingCityParams:
    """The simulated city that the real lots are laid out on.

    Parameters
    ----------
    cell_m : float
        Grid cell side (the paper: 512 m).
    side_cells : int
        Cells per side; 24 x 512 m covers 151 km², the paper's "about 150 km²".
    parking_fraction : float
        Fraction of the cells that hold parking, in (0, 1].
    bands : int
        Predictability bands (see :meth:`ParkingCity.from_series`), >= 1.
    seed : int
        Seed of the cell choice and the deal of lots to cells.
    deal : {"bands", "clustered"}
        ``bands``: every parking cell gets about the same number of lots of one band, and
        every distance holds every band; ``clustered``: lots per cell follow the measured
        :data:`LOTS_PER_CELL`, the fullest cells in the centre (``parking_fraction`` is
        then what the lots need).
    """

    cell_m: float = 512.0
    side_cells: int = 24
    parking_fraction: float = 0.5
    bands: int = 4
    seed: int = 0
    deal: str = "bands"

    def __post_init__(self) -> None:
        if self.deal not in DEALS:
            raise ParamError(f"deal must be one of {list(DEALS)}, got {self.deal!r}")
        if not (
            isinstance(self.cell_m, int | float) and math.isfinite(self.cell_m) and self.cell_m > 0
        ):
            raise ParamError(f"cell_m must be a finite number > 0, got {self.cell_m!r}")
        if not isinstance(self.side_cells, int) or self.side_cells < 1:
            raise ParamError(f"side_cells must be an integer >= 1, got {self.side_cells!r}")
        if not (isinstance(self.parking_fraction, int | float) and 0 < self.parking_fraction <= 1):
            raise ParamError(f"parking_fraction must be in (0, 1], got {self.parking_fraction!r}")
        if not isinstance(self.bands, int) or self.bands < 1:
            raise ParamError(f"bands must be an integer >= 1, got {self.bands!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ParamError(f"seed must be a non-negative integer, got {self.seed!r}")


@dataclass(frozen=True)
class ParkingCity:
    """Ground truth of the scheduling simulation: real lots on the city's grid.

    Every grid cell has a value at every sample time; cells without parking hold 0
    cars, 0 capacity and are never "open". Arrays are time-major, so the values of all
    cells at one time are one contiguous row: ``counts_tc[city.index_at(t)]``.

    Parameters
    ----------
    grid : Grid
        The city grid, centred on the depot at (0, 0).
    capacity : array of int, shape (n_cells,)
        Spaces per cell (sum over its lots).
    lot_cell : array of int, shape (n_lots,)
        Cell id of each lot of ``series``.
    band : array of int, shape (n_cells,)
        Predictability band of each parking cell (0 = most predictable), -1 elsewhere.
    t0_s, step_s : float
        Time axis, as in :class:`OccupancySeries`.
    counts_tc : array of float32, shape (n_times, n_cells)
        Parked cars.
    total_tc : array of float32, shape (n_times, n_cells)
        Cars that have arrived since ``t0_s`` (cumulative estimated arrivals).
    """

    grid: Grid
    capacity: IntArray
    lot_cell: IntArray
    band: IntArray
    t0_s: float
    step_s: float
    counts_tc: F32Array
    total_tc: F32Array

    @property
    def depot_xy_m(self) -> tuple[float, float]:
        """The depot (the centre of the city), local metres."""
        return (0.0, 0.0)

    @property
    def parking_cells(self) -> IntArray:
        """Ids of the cells that hold parking."""
        return np.flatnonzero(self.capacity > 0).astype(np.int64)

    @property
    def n_times(self) -> int:
        """Number of samples."""
        return int(self.counts_tc.shape[0])

    @property
    def end_s(self) -> float:
        """End of the time axis (exclusive)."""
        return self.t0_s + self.step_s * self.n_times

    def index_at(self, t_s: npt.ArrayLike) -> IntArray:
        """Sample in effect at ``t_s`` (the last at or before it), clipped to the axis."""
        k = np.floor((np.asarray(t_s, dtype=np.float64) - self.t0_s) / self.step_s)
        return np.clip(k, 0, self.n_times - 1).astype(np.int64)

    def counts(self, t_s: float) -> F32Array:
        """Parked cars in every cell at ``t_s`` (a view; do not modify)."""
        return self.counts_tc[int(self.index_at(t_s))]

    def open(self, t_s: float) -> BoolArray:
        """Cells with parking where at least half the spots are free at ``t_s``."""
        c = self.counts(t_s)
        return (self.capacity > 0) & (2 * c <= self.capacity)

    def total(self, t_s: float) -> F32Array:
        """Cars that have arrived in every cell since the start, at ``t_s``."""
        return self.total_tc[int(self.index_at(t_s))]

    def values(self, objective: str, t_s: float) -> FloatArray:
        """The true value of ``objective`` ("counts", "open" or "total") in every cell."""
        if objective == "counts":
            return self.counts(t_s).astype(np.float64)
        if objective == "open":
            return self.open(t_s).astype(np.float64)
        if objective == "total":
            return self.total(t_s).astype(np.float64)
        raise ParamError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")

    def value(self, objective: str, cell: int, t_s: float) -> float:
        """The true value of ``objective`` in one cell at ``t_s``."""
        if not 0 <= cell < self.grid.n_cells:
            raise ParamError(f"cell must be in 0..{self.grid.n_cells - 1}, got {cell!r}")
        return float(self.values(objective, t_s)[cell])

    @classmethod
    def from_series(
        cls, series: OccupancySeries, params: ParkingCityParams | None = None
    ) -> ParkingCity:
        """Lay the lots of ``series`` out on a city grid.

        The assignment rule (documented in docs/parking.md):

        1. ``round(parking_fraction * n_cells)`` cells are drawn at random (seeded) to
           hold parking.
        2. Lots are ranked by :meth:`OccupancySeries.residual_std` and cut into
           ``bands`` equal bands (band 0 the most predictable).
        3. The parking cells are sorted by distance from the depot and taken in blocks
           of ``bands``; each block gets a random permutation of the bands. So every
           distance from the depot holds predictable and unpredictable cells alike, and
           a policy cannot win by the geometry alone.
        4. Each band's lots (in random order) are dealt round-robin to that band's
           cells; a cell's series is the sum of its lots' series.

        With ``deal="clustered"`` instead (docs/scheduling.md, "The city"):

        1. Cell sizes (lots per cell) are drawn (seeded) from :data:`LOTS_PER_CELL`, the
           distribution measured on the data's geolocated car parks, until they hold
           every lot; that fixes the number of parking cells.
        2. The parking cells are the ones nearest the depot (ties at random), and the
           largest sizes go to the nearest: parking concentrates downtown, and the outer
           cells of the city hold one lot or none.
        3. Lots are dealt to cells at random, whatever their band (a lot's place in a
           city says nothing known about its predictability); ``band`` is then the band
           of the cell's summed series.

        Unknown values of a lot (before its first reading) are filled with its mean at
        that local time of day and kind of day, rounded, so the truth is defined
        everywhere. Arrivals are the positive increments of each cell's count.
        """
        p = params or ParkingCityParams()
        side = p.side_cells
        half = side * p.cell_m / 2
        grid = Grid(origin_m=(-half, -half), cell_m=float(p.cell_m), shape=(side, side))
        n_cells = grid.n_cells
        n_park = max(1, round(p.parking_fraction * n_cells))
        n_lots = len(series)
        if p.deal == "bands" and n_lots < n_park:
            raise ParamError(
                f"expected at least {n_park} lots for {n_park} parking cells, got {n_lots}"
            )
        if p.deal == "bands" and n_park < p.bands:
            raise ParamError(f"expected at least bands={p.bands} parking cells, got {n_park}")
        rng = np.random.default_rng(p.seed)
        score = series.residual_std()
        score = np.where(np.isfinite(score), score, np.inf)
        if p.deal == "clustered":
            lot_cell, by_dist, cell_band = _clustered(series, grid, p.bands, rng)
        else:
            lot_cell, by_dist, cell_band = _by_bands(score, grid, n_park, p.bands, rng)
        occ = _fill_unknown(series)
        counts = np.zeros((n_cells, series.n_times), dtype=np.float64)
        order = np.argsort(lot_cell, kind="stable")
        used, starts = np.unique(lot_cell[order], return_index=True)
        counts[used] = np.add.reduceat(occ[order], starts, axis=0)
        arrivals = np.zeros_like(counts)
        arrivals[:, 1:] = np.maximum(np.diff(counts, axis=1), 0.0)
        capacity = np.bincount(lot_cell, weights=series.capacity, minlength=n_cells)
        band = np.full(n_cells, -1, dtype=np.int64)
        band[by_dist] = cell_band
        return cls(
            grid=grid,
            capacity=capacity.astype(np.int64),
            lot_cell=lot_cell,
            band=band,
            t0_s=series.t0_s,
            step_s=series.step_s,
            counts_tc=np.ascontiguousarray(counts.T, dtype=np.float32),
            total_tc=np.ascontiguousarray(np.cumsum(arrivals, axis=1).T, dtype=np.float32),
        )


def _fill_unknown(series: OccupancySeries) -> FloatArray:
    """Occupancy with NaNs replaced by the place's rounded profile mean (or 0)."""
    occ = series.occupancy.astype(np.float64)
    if np.isfinite(occ).all():
        return occ
    mean, group = series.profile()
    guess = np.rint(np.nan_to_num(mean[:, group].astype(np.float64), nan=0.0))
    return np.where(np.isfinite(occ), occ, guess)


def _by_bands(
    score: FloatArray, grid: Grid, n_park: int, bands: int, rng: np.random.Generator
) -> tuple[IntArray, IntArray, IntArray]:
    """The ``bands`` deal: ``(lot_cell, parking cells by distance, their bands)``."""
    n_lots = len(score)
    cells = np.sort(rng.choice(grid.n_cells, n_park, replace=False))
    cx, cy = grid.id_centre_m(cells)
    by_dist = cells[np.lexsort((cells, np.hypot(cx, cy)))]
    cell_band = np.empty(n_park, dtype=np.int64)
    for start in range(0, n_park, bands):  # one iteration per block of cells
        block = min(bands, n_park - start)
        cell_band[start : start + block] = rng.permutation(bands)[:block]
    rank = np.empty(n_lots, dtype=np.int64)
    rank[np.lexsort((np.arange(n_lots), score))] = np.arange(n_lots)
    lot_band = rank * bands // n_lots
    lot_cell = np.empty(n_lots, dtype=np.int64)
    for b in range(bands):
        lots = rng.permutation(np.flatnonzero(lot_band == b))
        band_cells = by_dist[cell_band == b]
        if len(band_cells) == 0:
            raise ParamError(
                f"expected every band to get a cell; band {b} got none of {n_park} cells"
            )
        lot_cell[lots] = band_cells[np.arange(len(lots)) % len(band_cells)]
    return lot_cell, by_dist.astype(np.int64), cell_band


def _clustered(
    series: OccupancySeries, grid: Grid, bands: int, rng: np.random.Generator
) -> tuple[IntArray, IntArray, IntArray]:
    """The ``clustered`` deal: ``(lot_cell, parking cells by distance, their bands)``."""
    n_lots = len(series)
    sizes_tab = np.asarray(list(LOTS_PER_CELL), dtype=np.int64)
    freq = np.asarray(list(LOTS_PER_CELL.values()), dtype=np.float64)
    # Enough draws to hold every lot (each holds at least one), then cut at the lot count.
    draws = rng.choice(sizes_tab, size=n_lots, p=freq / freq.sum())
    n_park = int(np.searchsorted(np.cumsum(draws), n_lots) + 1)
    sizes = draws[:n_park].copy()
    sizes[-1] -= int(sizes.sum()) - n_lots
    if n_park > grid.n_cells:
        raise ParamError(
            f"expected the {n_lots} lots to fit in {grid.n_cells} cells, they need {n_park}"
        )
    ids = np.arange(grid.n_cells)
    cx, cy = grid.id_centre_m(ids)
    by_dist = ids[np.lexsort((rng.random(grid.n_cells), np.hypot(cx, cy)))][:n_park]
    sizes = np.sort(sizes)[::-1]  # the fullest cells nearest the centre
    lot_cell = np.repeat(by_dist, sizes)[rng.permutation(n_lots)].astype(np.int64)
    # A cell's band: the rank of its summed series' unpredictability.
    occ = np.nan_to_num(series.occupancy.astype(np.float64))
    order = np.argsort(lot_cell, kind="stable")
    used, starts = np.unique(lot_cell[order], return_index=True)
    summed = np.add.reduceat(occ[order], starts, axis=0)
    cap = np.bincount(lot_cell, weights=series.capacity, minlength=grid.n_cells)[used]
    step = max(1, round(3600.0 / series.step_s))
    change = np.abs(np.diff(summed[:, ::step], axis=1)).mean(axis=1) / np.maximum(cap, 1.0)
    rank = np.empty(len(used), dtype=np.int64)
    rank[np.lexsort((used, change))] = np.arange(len(used))
    band_of = np.full(grid.n_cells, -1, dtype=np.int64)
    band_of[used] = rank * bands // len(used)
    cell_band = band_of[by_dist]
    return lot_cell, by_dist.astype(np.int64), cell_band
