"""The routing problem (depot, drones, cells with prizes) and its solution (a plan).

A drone starts where it is now (in the air or at the depot), visits cells, and lands at
the depot; the whole route, flight time plus the dwell time over each cell, must fit in
the battery time it has left. Visiting a cell collects its prize (the cell's current
priority). Cells on the route of a drone that is already flying are *claimed*: they are
excluded, so idle drones are routed without duplicating the flying ones.

The JSON problem format (``skyquery route --problem FILE``)
---------------------------------------------------------

One object; lengths in metres in the region's local frame (x east, y north), times in
seconds, speeds in metres per second::

    {
      "depot":   {"x_m": 0.0, "y_m": 0.0},                    required
      "metric":  "euclidean" | "manhattan",                    optional, default "euclidean"
      "drones":  [                                             required (may be empty)
        {"name": "d1",                                         optional, default "drone<i>"
         "x_m": 0.0, "y_m": 0.0,                               optional, default: at the depot
         "battery_s": 1800.0,                                  required, > = 0
         "speed_mps": 10.0}                                    required, > 0
      ],
      "cells":   [                                             required (may be empty)
        {"id": 17,                                             optional, default: the list index
         "x_m": 120.0, "y_m": -40.0,                           required
         "prize": 3.5,                                         required, >= 0
         "dwell_s": 20.0}                                      optional, default 0, >= 0
      ],
      "claimed": [17, 18]                                      optional: cell ids already on
    }                                                          a flying drone's route

Every number must be finite. Unknown keys are an error, so that a misspelt key never
silently falls back to a default.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from skyquery.arrays import FloatArray, IntArray
from skyquery.errors import RoutingError
from skyquery.routing.costs import METRICS, distance_matrix_m

#: A route counts as within the battery when its duration is at most
#: ``battery_s * (1 + BATTERY_RTOL)``: float sums of the same legs in another order
#: differ in the last bits, and that must not turn an optimal route into a violation.
BATTERY_RTOL = 1e-9


def _finite(value: float, what: str) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise RoutingError(f"{what} must be a finite number, got {value!r}")
    return v


@dataclass(frozen=True)
class Drone:
    """One drone to route.

    Parameters
    ----------
    name : str
        Shown in plans and messages.
    x_m, y_m : float
        Where the drone is now, in the local frame (the depot when it is on the pad).
    battery_s : float
        Flight time left in the battery, seconds (>= 0).
    speed_mps : float
        Cruise speed, metres per second (> 0).
    """

    name: str
    x_m: float
    y_m: float
    battery_s: float
    speed_mps: float

    def __post_init__(self) -> None:
        for attr in ("x_m", "y_m", "battery_s", "speed_mps"):
            _finite(getattr(self, attr), f"drone {self.name!r} {attr}")
        if self.battery_s < 0:
            raise RoutingError(
                f"drone {self.name!r} battery_s must be >= 0, got {self.battery_s!r}"
            )
        if self.speed_mps <= 0:
            raise RoutingError(f"drone {self.name!r} speed_mps must be > 0, got {self.speed_mps!r}")


@dataclass(frozen=True)
class Cells:
    """Parallel columns describing the cells that can be visited.

    Parameters
    ----------
    ids : array of int
        Cell identifiers (grid cell ids, or instance row numbers); unique.
    x_m, y_m : array of float
        Cell centres in the local frame.
    prize : array of float
        Reward for visiting the cell (its current priority); >= 0.
    dwell_s : array of float
        Time the drone hovers over the cell to capture video; >= 0.

    Examples
    --------
    >>> cells = Cells.from_columns(x_m=[0.0, 10.0], y_m=[5.0, 5.0], prize=[1.0, 2.0])
    >>> len(cells), cells.ids.tolist()
    (2, [0, 1])
    """

    ids: IntArray
    x_m: FloatArray
    y_m: FloatArray
    prize: FloatArray
    dwell_s: FloatArray

    @classmethod
    def from_columns(
        cls,
        *,
        x_m: Iterable[float],
        y_m: Iterable[float],
        prize: Iterable[float],
        dwell_s: Iterable[float] | float = 0.0,
        ids: Iterable[int] | None = None,
    ) -> Cells:
        """Build cells from any sequences; ``ids`` default to 0..n-1, dwell to 0 s."""
        x = np.asarray(list(x_m) if not isinstance(x_m, np.ndarray) else x_m, dtype=np.float64)
        n = len(x)
        dwell = (
            np.full(n, float(dwell_s))
            if isinstance(dwell_s, int | float)
            else np.asarray(list(dwell_s), dtype=np.float64)
        )
        ident = np.arange(n, dtype=np.int64) if ids is None else np.asarray(list(ids))
        return cls(
            ids=ident.astype(np.int64),
            x_m=x,
            y_m=np.asarray(list(y_m), dtype=np.float64),
            prize=np.asarray(list(prize), dtype=np.float64),
            dwell_s=dwell,
        )

    @classmethod
    def empty(cls) -> Cells:
        """No cells."""
        return cls.from_columns(x_m=[], y_m=[], prize=[])

    def __post_init__(self) -> None:
        n = len(self.ids)
        for name in ("x_m", "y_m", "prize", "dwell_s"):
            col = getattr(self, name)
            if np.ndim(col) != 1 or len(col) != n:
                raise RoutingError(
                    f"cell column {name!r} must have {n} values like 'ids', got shape "
                    f"{np.shape(col)}"
                )
            bad = ~np.isfinite(col)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise RoutingError(
                    f"cell {name} must be finite, got {float(col[i])!r} for cell id {self.ids[i]}"
                )
        for name in ("prize", "dwell_s"):
            col = getattr(self, name)
            neg = col < 0
            if neg.any():
                i = int(np.flatnonzero(neg)[0])
                raise RoutingError(
                    f"cell {name} must be >= 0, got {float(col[i])!r} for cell id {self.ids[i]}"
                )
        if len(np.unique(self.ids)) != n:
            vals, counts = np.unique(self.ids, return_counts=True)
            raise RoutingError(f"cell ids must be unique, got id {vals[counts > 1][0]} twice")

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def xy_m(self) -> FloatArray:
        """Cell centres as an (n, 2) array."""
        return np.column_stack([self.x_m, self.y_m]).astype(np.float64)

    def __getitem__(self, index: npt.ArrayLike) -> Cells:
        """Select cells by a boolean mask or an index array."""
        idx = np.asarray(index)
        return Cells(
            ids=self.ids[idx],
            x_m=self.x_m[idx],
            y_m=self.y_m[idx],
            prize=self.prize[idx],
            dwell_s=self.dwell_s[idx],
        )


@dataclass(frozen=True)
class RoutingProblem:
    """Depot, drones and cells: the prize-collecting VRP that :func:`solve` answers.

    Parameters
    ----------
    depot_xy_m : (float, float)
        Where every route ends (the landing pad), local frame.
    drones : tuple of Drone
        The drones to route now (may be empty).
    cells : Cells
        The cells with their prizes and dwell times.
    metric : {"euclidean", "manhattan"}
        How flight distance is measured.
    claimed_ids : tuple of int
        Ids of cells already on the route of a drone that is flying; they are excluded.

    Examples
    --------
    >>> p = RoutingProblem(
    ...     depot_xy_m=(0.0, 0.0),
    ...     drones=(Drone("d1", 0.0, 0.0, battery_s=100.0, speed_mps=1.0),),
    ...     cells=Cells.from_columns(x_m=[10.0], y_m=[0.0], prize=[1.0]),
    ... )
    >>> round(p.route_duration_s(0, [0]), 6)
    20.0
    """

    depot_xy_m: tuple[float, float]
    drones: tuple[Drone, ...]
    cells: Cells
    metric: str = "euclidean"
    claimed_ids: tuple[int, ...] = ()
    _dist_m: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.depot_xy_m) != 2:
            raise RoutingError(f"depot_xy_m must be (x, y), got {self.depot_xy_m!r}")
        object.__setattr__(
            self,
            "depot_xy_m",
            (_finite(self.depot_xy_m[0], "depot x_m"), _finite(self.depot_xy_m[1], "depot y_m")),
        )
        object.__setattr__(self, "drones", tuple(self.drones))
        if self.metric not in METRICS:
            raise RoutingError(f"metric must be one of {', '.join(METRICS)}, got {self.metric!r}")
        names = [d.name for d in self.drones]
        if len(set(names)) != len(names):
            raise RoutingError(f"drone names must be unique, got {names}")
        known = set(self.cells.ids.tolist())
        for cid in self.claimed_ids:
            if int(cid) not in known:
                raise RoutingError(f"claimed cell id {cid} is not among the problem's cells")
        object.__setattr__(self, "claimed_ids", tuple(int(c) for c in self.claimed_ids))
        object.__setattr__(self, "_dist_m", distance_matrix_m(self.node_xy_m, self.metric))

    # Node layout shared by the solvers: 0 = depot, 1..k = drone starts, k+1.. = cells.
    @property
    def node_xy_m(self) -> FloatArray:
        """Node coordinates: the depot, then each drone's start, then each cell."""
        starts = np.array([[d.x_m, d.y_m] for d in self.drones], dtype=np.float64).reshape(-1, 2)
        return np.vstack([np.array([self.depot_xy_m], dtype=np.float64), starts, self.cells.xy_m])

    @property
    def distance_m(self) -> FloatArray:
        """Distances between the nodes of :attr:`node_xy_m`, metres."""
        return self._dist_m

    def cell_node(self, cells: npt.ArrayLike) -> IntArray:
        """Node numbers of cell indices (positions in :attr:`cells`)."""
        return np.asarray(cells, dtype=np.int64) + 1 + len(self.drones)

    def route_duration_s(self, drone: int, cells: Sequence[int] | IntArray) -> float:
        """Flight plus dwell time of drone ``drone`` visiting ``cells`` in order, then landing.

        ``cells`` are indices into :attr:`cells` (not ids). Computed in float64.
        """
        d = self.drones[drone]
        path = np.concatenate([[1 + drone], self.cell_node(cells), [0]]).astype(np.int64)
        flight_m = float(self._dist_m[path[:-1], path[1:]].sum())
        dwell = float(self.cells.dwell_s[np.asarray(cells, dtype=np.int64)].sum())
        return flight_m / d.speed_mps + dwell

    # JSON -------------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "problem") -> RoutingProblem:
        """Build a problem from the JSON format described in the module docstring."""
        _keys(data, {"depot", "metric", "drones", "cells", "claimed"}, source)
        for key in ("depot", "drones", "cells"):
            if key not in data:
                raise RoutingError(f"{source}: expected a {key!r} key, found none")
        depot = data["depot"]
        if not isinstance(depot, Mapping):
            raise RoutingError(f"{source}: 'depot' must be an object, got {depot!r}")
        _keys(depot, {"x_m", "y_m"}, f"{source} depot")
        depot_xy = (_num(depot, "x_m", source), _num(depot, "y_m", source))
        drones = []
        for i, dd in enumerate(_list(data["drones"], "drones", source)):
            _keys(dd, {"name", "x_m", "y_m", "battery_s", "speed_mps"}, f"{source} drone {i}")
            drones.append(
                Drone(
                    name=str(dd.get("name", f"drone{i}")),
                    x_m=_num(dd, "x_m", source, depot_xy[0]),
                    y_m=_num(dd, "y_m", source, depot_xy[1]),
                    battery_s=_num(dd, "battery_s", source),
                    speed_mps=_num(dd, "speed_mps", source),
                )
            )
        rows = _list(data["cells"], "cells", source)
        for i, c in enumerate(rows):
            _keys(c, {"id", "x_m", "y_m", "prize", "dwell_s"}, f"{source} cell {i}")
        cells = Cells.from_columns(
            ids=[int(c.get("id", i)) for i, c in enumerate(rows)],
            x_m=[_num(c, "x_m", source) for c in rows],
            y_m=[_num(c, "y_m", source) for c in rows],
            prize=[_num(c, "prize", source) for c in rows],
            dwell_s=[_num(c, "dwell_s", source, 0.0) for c in rows],
        )
        claimed = [int(c) for c in _list(data.get("claimed", []), "claimed", source)]
        try:
            return cls(
                depot_xy_m=depot_xy,
                drones=tuple(drones),
                cells=cells,
                metric=str(data.get("metric", "euclidean")),
                claimed_ids=tuple(claimed),
            )
        except RoutingError as e:
            raise RoutingError(f"{source}: {e}") from None

    @classmethod
    def from_json(cls, path: str | Path) -> RoutingProblem:
        """Read a problem JSON file (format in the module docstring)."""
        p = Path(path)
        if p.is_dir():
            raise RoutingError(f"expected a problem JSON file, got the folder {p}")
        try:
            data = json.loads(p.read_text())
        except FileNotFoundError:
            raise RoutingError(f"expected a problem JSON file, found nothing at {p}") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise RoutingError(f"expected JSON in {p}, got a parse error: {e}") from None
        if not isinstance(data, Mapping):
            raise RoutingError(f"expected a JSON object in {p}, got {type(data).__name__}")
        try:
            return cls.from_dict(data, source=str(p))
        except (TypeError, ValueError) as e:
            if isinstance(e, RoutingError):
                raise
            raise RoutingError(f"{p}: expected numbers in the problem, got {e}") from None

    def to_dict(self) -> dict[str, Any]:
        """The problem in the JSON format of the module docstring."""
        c = self.cells
        return {
            "depot": {"x_m": self.depot_xy_m[0], "y_m": self.depot_xy_m[1]},
            "metric": self.metric,
            "drones": [
                {
                    "name": d.name,
                    "x_m": d.x_m,
                    "y_m": d.y_m,
                    "battery_s": d.battery_s,
                    "speed_mps": d.speed_mps,
                }
                for d in self.drones
            ],
            "cells": [
                {"id": int(i), "x_m": float(x), "y_m": float(y), "prize": float(p), "dwell_s": w}
                for i, x, y, p, w in zip(
                    c.ids.tolist(),
                    c.x_m.tolist(),
                    c.y_m.tolist(),
                    c.prize.tolist(),
                    c.dwell_s.tolist(),
                    strict=True,
                )
            ],
            "claimed": list(self.claimed_ids),
        }


def _keys(obj: Any, allowed: set[str], where: str) -> None:
    if not isinstance(obj, Mapping):
        raise RoutingError(f"{where}: expected an object, got {obj!r}")
    extra = sorted(set(obj) - allowed)
    if extra:
        raise RoutingError(
            f"{where}: expected keys among {sorted(allowed)}, got unknown key {extra[0]!r}"
        )


def _list(value: Any, key: str, source: str) -> list[Any]:
    if not isinstance(value, list):
        raise RoutingError(f"{source}: {key!r} must be a list, got {type(value).__name__}")
    return value


def _num(obj: Mapping[str, Any], key: str, source: str, default: float | None = None) -> float:
    if key not in obj:
        if default is None:
            raise RoutingError(f"{source}: expected key {key!r} in {dict(obj)!r}, found none")
        return default
    v = obj[key]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise RoutingError(f"{source}: {key!r} must be a number, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class Route:
    """One drone's route.

    Parameters
    ----------
    drone : int
        Index into the problem's drones.
    cells : array of int
        Indices into the problem's cells, in visiting order (empty: fly straight home).
    duration_s : float
        Flight plus dwell time, float64, from the drone's position to the depot.
    prize : float
        Sum of the prizes of the visited cells.
    """

    drone: int
    cells: IntArray
    duration_s: float
    prize: float


@dataclass(frozen=True)
class Plan:
    """The answer to a routing problem: one route per drone, in drone order.

    Parameters
    ----------
    routes : tuple of Route
        One per drone of the problem.
    score : float
        Total prize collected.
    solver : str
        Which solver produced the routes (``"ortools"``, ``"pyvrp"``, or ``"none"``).
    solve_time_s : float
        Wall-clock time spent in :func:`solve`.
    reason : str or None
        Why the plan visits nothing, when it visits nothing for a known reason.
    repaired : int
        Cells dropped after solving because integer rounding let a route exceed a battery.
    """

    routes: tuple[Route, ...]
    score: float
    solver: str
    solve_time_s: float
    reason: str | None = None
    repaired: int = 0

    def is_empty(self) -> bool:
        """True when no route visits a cell."""
        return all(len(r.cells) == 0 for r in self.routes)
