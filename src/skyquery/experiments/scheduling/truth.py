"""Ground truth for the scheduling simulation: what a drone would see over a cell.

The simulation only needs a small protocol, :class:`GroundTruth`: a grid with the depot at
its centre, the parking cells with their capacities, the true parked-car count of any cell
at any time, and the arrivals (new cars) between two times. Two implementations live here:

* :class:`SeriesTruth`, sampled occupancy series per parking cell (step functions between
  samples), which both the synthetic city and the real parking replay reduce to;
* :func:`synthetic_city`, a small documented synthetic city for tests and quick runs;
* :func:`from_parking_city`, a thin adapter over
  :class:`~skyquery.experiments.scheduling.parking_city.ParkingCity` (the real German
  parking occupancy of March and April 2021).

Arrivals. Occupancy data has no per-car records, so arrivals are derived from occupancy
increases: between two consecutive samples a cell gains ``max(occ[k+1] - occ[k], 0)`` new
cars (departures and arrivals inside one sampling interval cancel and are not counted).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from skyquery.arrays import FloatArray, IntArray
from skyquery.errors import ParamError
from skyquery.geo.grid import Grid
from skyquery.units import DAY_S

#: 2021-03-01 00:00 UTC, the start of the real data, also used by the synthetic city.
MARCH_2021_S = 1614556800.0


@runtime_checkable
class GroundTruth(Protocol):
    """What the simulation asks of a city.

    Attributes
    ----------
    grid : Grid
        The city grid (local metres, x east, y north); the depot is at ``depot_xy_m``.
    depot_xy_m : (float, float)
        Where drones take off and recharge (the centre of the city).
    cell_ids : array of int
        The parking cells (sorted, unique ids of ``grid``).
    capacity : array of float
        Parking spaces per parking cell (parallel to ``cell_ids``).
    start_s, end_s : float
        The time span the truth covers (Unix seconds, UTC).
    """

    @property
    def grid(self) -> Grid:
        """The city grid."""
        ...

    @property
    def depot_xy_m(self) -> tuple[float, float]:
        """The depot."""
        ...

    @property
    def cell_ids(self) -> IntArray:
        """The parking cells."""
        ...

    @property
    def capacity(self) -> FloatArray:
        """Spaces per parking cell."""
        ...

    @property
    def start_s(self) -> float:
        """First time covered."""
        ...

    @property
    def end_s(self) -> float:
        """Last time covered."""
        ...

    def value(self, cell_ids: npt.ArrayLike, t_s: npt.ArrayLike) -> FloatArray:
        """True parked cars in each cell at ``t_s`` (broadcast); 0 in non-parking cells."""
        ...

    def new_cars(
        self, cell_ids: npt.ArrayLike, t0_s: npt.ArrayLike, t1_s: npt.ArrayLike
    ) -> FloatArray:
        """Cars that arrived in each cell in ``(t0_s, t1_s]`` (broadcast)."""
        ...


@dataclass(frozen=True)
class SeriesTruth:
    """Occupancy sampled at common times, held constant between samples.

    Parameters
    ----------
    grid : Grid
        The city grid.
    depot_xy_m : (float, float)
        The depot.
    cell_ids : (n,) int
        Parking cells, sorted and unique.
    capacity : (n,) float
        Spaces per parking cell.
    times_s : (T,) float
        Sample times, increasing.
    occupancy : (T, n) float
        Parked cars per sample and cell (>= 0).
    label : str
        Where the data came from (shown in results).
    band : (n,) int, optional
        A predictability band per parking cell (0: the most predictable), for reports.

    Examples
    --------
    >>> g = Grid((0.0, 0.0), 512.0, (1, 2))
    >>> s = SeriesTruth(g, (512.0, 256.0), np.array([1]), np.array([10.0]),
    ...                 np.array([0.0, 60.0]), np.array([[2.0], [5.0]]))
    >>> s.value([1, 0], 59.0).tolist(), s.new_cars([1], 0.0, 60.0).tolist()
    ([2.0, 0.0], [3.0])
    """

    grid: Grid
    depot_xy_m: tuple[float, float]
    cell_ids: IntArray
    capacity: FloatArray
    times_s: FloatArray
    occupancy: FloatArray
    label: str = "series"
    band: IntArray | None = None
    _arrivals: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        ids = np.asarray(self.cell_ids, dtype=np.int64)
        t = np.asarray(self.times_s, dtype=np.float64)
        occ = np.asarray(self.occupancy, dtype=np.float64)
        cap = np.asarray(self.capacity, dtype=np.float64)
        if len(ids) == 0:
            raise ParamError("a ground truth needs at least one parking cell, got none")
        if np.any(np.diff(ids) <= 0):
            raise ParamError("parking cell ids must be sorted and unique, got repeats or disorder")
        if ids.min() < 0 or ids.max() >= self.grid.n_cells:
            raise ParamError(f"parking cell ids must lie on the {self.grid.shape} grid")
        if len(t) < 1 or np.any(np.diff(t) <= 0) or not np.isfinite(t).all():
            raise ParamError("sample times must be finite and strictly increasing")
        if occ.shape != (len(t), len(ids)):
            raise ParamError(
                f"occupancy must have shape (times, cells) = {(len(t), len(ids))}, got {occ.shape}"
            )
        if cap.shape != ids.shape:
            raise ParamError(f"capacity must have one value per cell ({len(ids)}), got {cap.shape}")
        if not np.isfinite(occ).all() or occ.min() < 0:
            raise ParamError("occupancy must be finite and >= 0")
        gain = np.maximum(np.diff(occ, axis=0), 0.0)
        arrivals = np.vstack([np.zeros((1, len(ids))), np.cumsum(gain, axis=0)])
        for name, val in (("cell_ids", ids), ("times_s", t), ("occupancy", occ), ("capacity", cap)):
            object.__setattr__(self, name, val)
        if self.band is not None:
            band = np.asarray(self.band, dtype=np.int64)
            if band.shape != ids.shape:
                raise ParamError(
                    f"band must have one value per cell ({len(ids)}), got {band.shape}"
                )
            object.__setattr__(self, "band", band)
        object.__setattr__(
            self, "depot_xy_m", (float(self.depot_xy_m[0]), float(self.depot_xy_m[1]))
        )
        object.__setattr__(self, "_arrivals", arrivals)

    @property
    def start_s(self) -> float:
        """The first sample time."""
        return float(self.times_s[0])

    @property
    def end_s(self) -> float:
        """The last sample time."""
        return float(self.times_s[-1])

    def _lookup(self, table: FloatArray, cell_ids: npt.ArrayLike, t_s: npt.ArrayLike) -> FloatArray:
        c, t = np.broadcast_arrays(np.asarray(cell_ids, np.int64), np.asarray(t_s, np.float64))
        col = np.minimum(np.searchsorted(self.cell_ids, c), len(self.cell_ids) - 1)
        parking = self.cell_ids[col] == c
        k = np.clip(np.searchsorted(self.times_s, t, side="right") - 1, 0, len(self.times_s) - 1)
        out: FloatArray = np.where(parking, table[k, col], 0.0)
        return out

    def value(self, cell_ids: npt.ArrayLike, t_s: npt.ArrayLike) -> FloatArray:
        """Parked cars at ``t_s``: the latest sample at or before it (the first one before)."""
        return self._lookup(self.occupancy, cell_ids, t_s)

    def new_cars(
        self, cell_ids: npt.ArrayLike, t0_s: npt.ArrayLike, t1_s: npt.ArrayLike
    ) -> FloatArray:
        """Occupancy increases summed over the samples in ``(t0_s, t1_s]``."""
        return self._lookup(self._arrivals, cell_ids, t1_s) - self._lookup(
            self._arrivals, cell_ids, t0_s
        )


@dataclass(frozen=True)
class SyntheticCityParams:
    """A small synthetic city for tests and quick runs (see :func:`synthetic_city`).

    Parameters
    ----------
    n_side : int
        Cells per side (the grid is ``n_side`` x ``n_side``); the depot is at the centre.
    cell_m : float
        Cell side, metres.
    parking_fraction : float
        Share of cells with parking, in (0, 1].
    days : float
        Length of the series.
    step_s : float
        Sampling interval of the series.
    tiers : tuple of float
        Noise levels (a fraction of capacity per sqrt(hour)) that the parking cells are dealt
        round-robin; 0 makes a perfectly predictable (constant) cell.
    seed : int
        Seed of capacities, profiles and noise.
    """

    n_side: int = 8
    cell_m: float = 512.0
    parking_fraction: float = 0.5
    days: float = 7.0
    step_s: float = 300.0
    tiers: tuple[float, ...] = (0.0, 0.02, 0.25)
    seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.n_side, bool) or not isinstance(self.n_side, int) or self.n_side < 1:
            raise ParamError(f"n_side must be an integer >= 1, got {self.n_side!r}")
        for name in ("cell_m", "days", "step_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ParamError(f"{name} must be a finite number > 0, got {v!r}")
        if not 0 < self.parking_fraction <= 1:
            raise ParamError(f"parking_fraction must be in (0, 1], got {self.parking_fraction!r}")
        if not self.tiers or any(not (math.isfinite(s) and s >= 0) for s in self.tiers):
            raise ParamError(f"tiers must be finite noise levels >= 0, got {self.tiers!r}")


def synthetic_city(params: SyntheticCityParams | None = None) -> SeriesTruth:
    """A synthetic city whose parking cells differ in predictability.

    Each parking cell has a capacity of 20..120 spaces. Its occupancy fraction is a daily
    profile (a lot-specific mean level plus a smooth bump around a lot-specific peak hour)
    plus a mean-reverting random walk whose size is the cell's tier (dealt round-robin
    from ``params.tiers``). A tier-0 cell is perfectly predictable: it holds a constant
    count. Counts are rounded and clipped to ``[0, capacity]``.

    Examples
    --------
    >>> city = synthetic_city(SyntheticCityParams(n_side=4, days=1.0))
    >>> city.grid.shape, len(city.cell_ids)
    ((4, 4), 8)
    """
    p = params or SyntheticCityParams()
    rng = np.random.default_rng(p.seed)
    half = p.n_side * p.cell_m / 2.0
    grid = Grid((-half, -half), float(p.cell_m), (p.n_side, p.n_side))
    n_park = max(1, round(p.parking_fraction * grid.n_cells))
    ids = np.sort(rng.choice(grid.n_cells, size=n_park, replace=False)).astype(np.int64)
    cap = rng.integers(20, 121, size=n_park).astype(np.float64)
    tier = np.asarray(p.tiers, dtype=np.float64)[np.arange(n_park) % len(p.tiers)]
    rng.shuffle(tier)
    t = MARCH_2021_S + np.arange(0.0, p.days * DAY_S + p.step_s / 2, p.step_s)
    hours = (t - MARCH_2021_S) / 3600.0
    level = rng.uniform(0.2, 0.6, n_park)
    amp = rng.uniform(0.1, 0.35, n_park)
    peak_h = rng.uniform(8.0, 20.0, n_park)
    tod = np.mod(hours[:, None] - peak_h[None, :] + 12.0, 24.0) - 12.0
    frac = level + amp * np.exp(-0.5 * (tod / 2.5) ** 2)
    # Mean-reverting walk (Ornstein-Uhlenbeck, time constant 6 h) of size tier/sqrt(h).
    dt_h = p.step_s / 3600.0
    decay = math.exp(-dt_h / 6.0)
    shocks = rng.standard_normal((len(t), n_park)) * tier[None, :] * math.sqrt(dt_h)
    walk = np.zeros_like(shocks)
    for k in range(1, len(t)):  # a recurrence over time steps, vectorised over cells
        walk[k] = walk[k - 1] * decay + shocks[k]
    frac = frac + walk
    # Tier-0 cells are constant: perfectly predictable.
    frac[:, tier == 0] = level[tier == 0]
    occ = np.clip(np.rint(frac * cap[None, :]), 0.0, cap[None, :])
    return SeriesTruth(grid, (0.0, 0.0), ids, cap, t, occ, label=f"synthetic(seed={p.seed})")


def from_parking_city(city: Any) -> GroundTruth:
    """Adapt a ``skyquery.experiments.scheduling.parking.ParkingCity`` to :class:`GroundTruth`.

    A ``ParkingCity`` holds every cell's counts on a regular time axis (``counts_tc`` of
    shape ``(times, cells)``, ``t0_s``, ``step_s``) and its capacities; its parking cells
    (capacity > 0) become a :class:`SeriesTruth`, whose arrivals are the positive
    increments of each cell's count, as ``ParkingCity.total_tc`` defines them. An object
    with ``cell_ids``, ``capacity`` (per parking cell), ``times_s`` and ``occupancy`` is
    wrapped as it is.
    """
    if isinstance(city, SeriesTruth):
        return city
    grid = getattr(city, "grid", None)
    if grid is None:
        raise ParamError("expected a parking city with a grid, got one without")
    depot = getattr(city, "depot_xy_m", None)
    if depot is None:
        x0, y0, x1, y1 = grid.bounds_m
        depot = ((x0 + x1) / 2.0, (y0 + y1) / 2.0)
    if all(hasattr(city, n) for n in ("counts_tc", "t0_s", "step_s", "capacity")):
        cap = np.asarray(city.capacity, np.float64)
        cells = np.flatnonzero(cap > 0).astype(np.int64)
        counts = np.asarray(city.counts_tc)
        times = float(city.t0_s) + float(city.step_s) * np.arange(counts.shape[0], dtype=np.float64)
        occ = counts[:, cells].astype(np.float64)
        band = getattr(city, "band", None)
        return SeriesTruth(
            grid,
            depot,
            cells,
            cap[cells],
            np.asarray(times, np.float64),
            occ,
            "parking:germany_2021",
            None if band is None else np.asarray(band, np.int64)[cells],
        )
    needed = ("cell_ids", "capacity", "times_s", "occupancy")
    missing = [n for n in needed if not hasattr(city, n)]
    if missing:
        raise ParamError(
            f"expected a parking city with counts_tc, t0_s, step_s or with "
            f"{', '.join(needed)}, got one without {', '.join(missing)}"
        )
    return SeriesTruth(
        grid,
        (float(depot[0]), float(depot[1])),
        np.asarray(city.cell_ids, np.int64),
        np.asarray(city.capacity, np.float64),
        np.asarray(city.times_s, np.float64),
        np.asarray(city.occupancy, np.float64),
        label="parking:germany_2021",
    )
