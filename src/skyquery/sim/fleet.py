"""A fleet scenario: N drones fly sorties from the depot over hours, one flight directory each.

Each drone repeats a cycle: take off from the landing pad, fly the route its
:class:`RouteSource` gives it (capped at ``sortie_max_minutes``), land, swap or charge the
battery for ``recharge_minutes``, and go again, until the scenario's end. Drones take off
``stagger_minutes`` apart, so they do not all sit on the pad at once. All flights share one
:class:`~skyquery.sim.agents.Agents` (the same cars and pedestrians over the whole window),
and the world's ground truth is written once.

Output (``out_dir``)::

    scenario.json            "simulator": "skyquery", the id prefix, the parameters and one
                             entry per flight (id, drone, times, dir)
    world/                   spots.csv, lots.csv, parked_intervals.csv, jaywalks.csv,
                             cycle_lane_stops.csv, over the whole scenario window
    world/layers/            the world's layer masks (skyquery.sim.layers), drawn once
    flights/<flight_id>/     a flight directory (see skyquery.sim.scenario), without
                             groundtruth/world/, its layers/ hard-linked to world/layers/

Flight ids are ``<prefix>-d<drone>-s<sortie>``; the prefix is derived from the inputs and
the output folder unless given, so two fleets (or a fleet and a single flight) never share
an id. The whole folder is built under a temporary name and renamed into place at the end:
an error or Ctrl-C leaves nothing at ``out_dir``.

Fast mode (``render=False``, the default here) is what makes hours of a fleet affordable:
poses, footprints and per-frame objects are written, video is not.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from skyquery.errors import ParamError
from skyquery.flight.groundtruth import WORLD_DIR
from skyquery.flight.io import LAYERS_DIR, staged_dir
from skyquery.sim.agents import Agents, AgentsParams
from skyquery.sim.drone import DroneParams, Route, Trajectory
from skyquery.sim.ids import check_flight_id, derived_id
from skyquery.sim.layers import write_layers
from skyquery.sim.outdir import FLEET_MARK, SCENARIO_JSON, check_out_dir
from skyquery.sim.scenario import DEFAULT_START_T, ScenarioParams, run_flight, write_world_truth
from skyquery.sim.world import World

#: A sortie with less time than this left before the window closes is not flown.
MIN_SORTIE_S = 30.0


class RouteSource(Protocol):
    """Gives each drone its next route (waypoints in local metres, starting at the depot)."""

    def next_route(
        self, drone: int, sortie: int, t_s: float, depot_m: tuple[float, float]
    ) -> Route:
        """The route of ``drone``'s ``sortie``-th flight, taking off at Unix time ``t_s``."""
        ...


@dataclass(frozen=True)
class FixedRoutes:
    """Drone ``k`` flies ``routes[k % len(routes)]`` on every sortie, from and back to the depot.

    The depot is prepended and appended to each route, so a sortie takes off and lands on
    the pad.
    """

    routes: tuple[Route, ...]

    def __post_init__(self) -> None:
        if not self.routes:
            raise ParamError("FixedRoutes needs at least one route, got none")

    def next_route(
        self, drone: int, sortie: int, t_s: float, depot_m: tuple[float, float]
    ) -> Route:
        """The drone's fixed route, from and back to the depot."""
        wp = self.routes[drone % len(self.routes)].waypoints_m
        return Route(np.vstack([depot_m, wp, depot_m]))


@dataclass(frozen=True)
class RandomVisits:
    """Each sortie visits ``n_points`` uniformly random points of ``bounds_m``, then returns.

    Seeded by ``(seed, drone, sortie)``, so a sortie's route does not depend on how many
    other drones or sorties there are.
    """

    bounds_m: tuple[float, float, float, float]
    n_points: int = 6
    seed: int = 0

    def __post_init__(self) -> None:
        x0, y0, x1, y1 = self.bounds_m
        if not (x1 > x0 and y1 > y0):
            raise ParamError(f"RandomVisits needs a non-empty box, got {self.bounds_m!r}")
        if not (1 <= int(self.n_points) <= 1000):
            raise ParamError(f"RandomVisits n_points must be in [1, 1000], got {self.n_points!r}")

    def next_route(
        self, drone: int, sortie: int, t_s: float, depot_m: tuple[float, float]
    ) -> Route:
        """Depot, ``n_points`` random points, depot."""
        rng = np.random.default_rng([self.seed, 303, drone, sortie])
        x0, y0, x1, y1 = self.bounds_m
        pts = np.column_stack(
            [rng.uniform(x0, x1, self.n_points), rng.uniform(y0, y1, self.n_points)]
        )
        return Route(np.vstack([depot_m, pts, depot_m]))


@dataclass(frozen=True)
class FleetParams:
    """A fleet over a time window.

    Parameters
    ----------
    seed : int
        Seeds the agents and, per flight, the sensors and camera (flight ``i`` gets
        ``seed * 1000 + i``).
    n_drones : int
        Drones flying from the depot.
    hours : float
        Length of the window (minutes to a day).
    start_t : float
        Unix time at which the window opens.
    sortie_max_minutes : float
        Longest sortie: 25 min keeps about 40 % reserve on a Mavic-class battery (46 min
        hover, see :mod:`skyquery.sim.drone`); a longer route is cut there.
    recharge_minutes : float
        Time on the pad between sorties (10 min: a battery swap and upload).
    stagger_minutes : float
        Take-off offset between consecutive drones.
    render : bool
        Render video (slow: about real time at 1080p); False by default for long runs.
    fps, camera_scale, crf : float, float, int
        As in :class:`~skyquery.sim.scenario.ScenarioParams`.
    drone : DroneParams
        Shared by every drone.
    agents : AgentsParams or None
        The world's agents (seeded from ``seed`` when None).
    id_prefix : str or None
        Flight ids are ``<id_prefix>-d<drone>-s<sortie>``. None (the default) derives a
        prefix ``sim-<hash>`` from the inputs and the output folder.
    """

    seed: int = 0
    n_drones: int = 2
    hours: float = 1.0
    start_t: float = DEFAULT_START_T
    sortie_max_minutes: float = 25.0
    recharge_minutes: float = 10.0
    stagger_minutes: float = 5.0
    render: bool = False
    fps: float = 30.0
    camera_scale: float = 1.0
    crf: int = 23
    drone: DroneParams = field(default_factory=DroneParams)
    agents: AgentsParams | None = None
    id_prefix: str | None = None

    def __post_init__(self) -> None:
        if not (1 <= int(self.n_drones) <= 100) or int(self.n_drones) != self.n_drones:
            raise ParamError(
                f"fleet n_drones must be an integer in [1, 100], got {self.n_drones!r}"
            )
        if not (0.0 < float(self.hours) <= 24.0):
            raise ParamError(f"fleet hours must be in (0, 24], got {self.hours!r}")
        if not (0.5 <= float(self.sortie_max_minutes) <= 120.0):
            raise ParamError(
                f"fleet sortie_max_minutes must be in [0.5, 120], got {self.sortie_max_minutes!r}"
            )
        for name in ("recharge_minutes", "stagger_minutes"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and 0.0 <= v <= 600.0):
                raise ParamError(f"fleet {name} must be in [0, 600], got {v!r}")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**53):
            raise ParamError(f"fleet seed must be an integer in [0, 2**53), got {self.seed!r}")
        if self.id_prefix is not None:
            check_flight_id(self.id_prefix, "fleet id_prefix")


@dataclass(frozen=True)
class FleetFlight:
    """One sortie of a fleet scenario."""

    flight_id: str
    drone: int
    sortie: int
    start_t: float
    end_t: float
    out_dir: Path
    n_frames: int


@dataclass(frozen=True)
class FleetResult:
    """What a fleet run wrote."""

    out_dir: Path
    flights: tuple[FleetFlight, ...]


def plan_sorties(
    world: World, routes: RouteSource, params: FleetParams
) -> list[tuple[int, int, float, float, Route]]:
    """The schedule: ``(drone, sortie, start_t, duration_s, route)`` in take-off order.

    A sortie that could not finish before the window closes is shortened to end with it;
    one with less than 30 s left is not flown.
    """
    end = params.start_t + params.hours * 3600.0
    out = []
    for k in range(int(params.n_drones)):
        t = params.start_t + k * params.stagger_minutes * 60.0
        sortie = 0
        while end - t >= MIN_SORTIE_S:
            route = routes.next_route(k, sortie, t, world.pad_center_m)
            dur = Trajectory(route, params.drone).duration_s
            dur = min(dur, params.sortie_max_minutes * 60.0, end - t)
            out.append((k, sortie, t, dur, route))
            t += dur + params.recharge_minutes * 60.0
            sortie += 1
    out.sort(key=lambda s: (s[2], s[0]))
    return out


def run_fleet(
    world: World,
    routes: RouteSource | Sequence[Route],
    params: FleetParams,
    out_dir: str | Path,
    on_flight: Callable[[int, int], None] | None = None,
    *,
    overwrite: bool = False,
) -> FleetResult:
    """Fly a fleet over ``world`` and write one flight directory per sortie.

    Parameters
    ----------
    world : World
        The world.
    routes : RouteSource or sequence of Route
        Where each sortie goes; a plain list of routes means :class:`FixedRoutes`.
    params : FleetParams
        Drones, window, fast mode.
    out_dir : path
        Created (with parents) when complete; see the module docstring for the layout. It
        must not exist or be empty, unless ``overwrite`` is true and it is a simulator
        output (:func:`skyquery.sim.outdir.check_out_dir`).
    on_flight : callable, optional
        Called as ``on_flight(done, total)`` after each flight.
    overwrite : bool
        Replace an existing simulator output at ``out_dir``.

    Returns
    -------
    FleetResult
    """
    source: RouteSource = FixedRoutes(tuple(routes)) if isinstance(routes, Sequence) else routes
    out = Path(out_dir)
    check_out_dir(out, overwrite)
    prefix = params.id_prefix or derived_id(
        "sim", world.params, world.ortho is not None, source, params, out.absolute()
    )
    with staged_dir(out) as tmp:
        flights = _write_fleet(world, source, params, prefix, tmp, out, on_flight)
    return FleetResult(out, tuple(flights))


def _write_fleet(
    world: World,
    source: RouteSource,
    params: FleetParams,
    prefix: str,
    tmp: Path,
    out: Path,
    on_flight: Callable[[int, int], None] | None,
) -> list[FleetFlight]:
    """Write the fleet into the (empty, temporary) folder ``tmp`` that becomes ``out``."""
    (tmp / "flights").mkdir()
    window_s = params.hours * 3600.0
    agents = Agents(
        world.plan,
        params.agents or AgentsParams(seed=params.seed),
        params.start_t,
        window_s + 1.0,
    )
    write_world_truth(world, agents, tmp / WORLD_DIR)
    write_layers(world, tmp / WORLD_DIR / LAYERS_DIR)
    schedule = plan_sorties(world, source, params)
    flights: list[FleetFlight] = []
    for i, (k, sortie, t0, dur, route) in enumerate(schedule):
        fid = f"{prefix}-d{k + 1}-s{sortie + 1:03d}"
        sp = ScenarioParams(
            seed=params.seed * 1000 + i,
            minutes=dur / 60.0,
            start_t=t0,
            fps=params.fps,
            render=params.render,
            camera_scale=params.camera_scale,
            flight_id=fid,
            drone_name=f"{prefix}-drone-{k + 1}",
            drone=params.drone,
            crf=params.crf,
        )
        res = run_flight(
            world,
            route,
            sp,
            tmp / "flights" / fid,
            agents=agents,
            world_truth=False,
            layers_src=tmp / WORLD_DIR / LAYERS_DIR,
        )
        flights.append(
            FleetFlight(fid, k, sortie, t0, t0 + dur, out / "flights" / fid, res.n_frames)
        )
        if on_flight is not None:
            on_flight(i + 1, len(schedule))
    summary = {
        "simulator": FLEET_MARK,
        "id_prefix": prefix,
        "params": _jsonable(asdict(params)),
        "world_seed": world.params.seed,
        "flights": [
            {
                "id": f.flight_id,
                "drone": f.drone,
                "sortie": f.sortie,
                "start_t": round(f.start_t, 6),
                "end_t": round(f.end_t, 6),
                "dir": f"flights/{f.flight_id}",
                "n_frames": f.n_frames,
            }
            for f in flights
        ],
    }
    (tmp / SCENARIO_JSON).write_text(
        json.dumps(summary, indent=2, sort_keys=True) + "\n", encoding="utf-8"
    )
    return flights


def _jsonable(d: object) -> object:
    if isinstance(d, dict):
        return {str(k): _jsonable(v) for k, v in d.items()}
    if isinstance(d, list | tuple):
        return [_jsonable(v) for v in d]
    if isinstance(d, float):
        return round(d, 9)
    return d
