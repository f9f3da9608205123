"""``skyquery simulate`` as one function: check every option, then fly one drone or a fleet.

:class:`SimulateParams` holds the command's options and checks each number when built;
:func:`simulate` checks the paths (the world and route files, and ``out`` by the rule of
:mod:`skyquery.sim.outdir`) before it reads the world or writes anything, then runs
:func:`~skyquery.sim.scenario.run_flight` or :func:`~skyquery.sim.fleet.run_fleet`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from skyquery.errors import ParamError
from skyquery.sim.drone import Route
from skyquery.sim.fleet import (
    MIN_SORTIE_S,
    FleetParams,
    FleetResult,
    RandomVisits,
    RouteSource,
    run_fleet,
)
from skyquery.sim.gcp import MAX_GCPS, GcpSimParams, write_flight_gcps
from skyquery.sim.ids import check_flight_id
from skyquery.sim.outdir import check_out_dir
from skyquery.sim.scenario import FlightResult, ScenarioParams, run_flight
from skyquery.sim.worldfile import load_world

#: Runs longer than this (minutes) default to fast mode.
LONG_RUN_MIN = 30.0
#: The ``--route`` value that asks for random visits (a fleet).
RANDOM_ROUTE = "random"
#: Largest drone count, duration, seed of the command (the fleet's own limits).
MAX_DRONES = 100
MAX_MINUTES = 24 * 60.0
MAX_SEED = 2**31 - 1


@dataclass(frozen=True)
class SimulateParams:
    """The options of ``skyquery simulate``, each checked in ``__post_init__``.

    The numbers are checked first, then the paths (:func:`check_paths`), so that a bad
    option is refused before anything is read or written.

    Parameters
    ----------
    world : Path
        The world file (JSON or TOML).
    route : str
        A route file, or ``"random"`` for random visits (which runs a fleet).
    out : Path
        The flight directory (one drone) or the fleet folder to write.
    minutes : float
        Duration, in ``(0, 1440]``.
    seed : int
        In ``[0, 2**31)``.
    drones : int
        In ``[1, 100]``; more than one runs a fleet.
    fast : bool or None
        Skip rendering; None means render, except fleets and runs over
        :data:`LONG_RUN_MIN` minutes.
    scale : float
        Camera scale in ``[0.05, 2]`` (1 = 1920 x 1080).
    fps : float
        Video frame rate in ``[1, 120]``.
    flight_id : str or None
        The flight's id (a fleet: the prefix of its sortie ids); None derives one.
    force : bool
        Replace a previous simulator output at ``out``.
    gcps : int
        Ground control points to lay and mark in each flight's ``gcp_list.txt`` (0: none;
        :mod:`skyquery.sim.gcp`).
    gcp_noise_px : float
        Standard deviation of their marked pixels (full-resolution pixels, per axis).
    """

    world: Path
    route: str
    out: Path
    minutes: float = 2.0
    seed: int = 0
    drones: int = 1
    fast: bool | None = None
    scale: float = 1.0
    fps: float = 30.0
    flight_id: str | None = None
    force: bool = False
    gcps: int = 0
    gcp_noise_px: float = 1.0

    def __post_init__(self) -> None:
        _in_range("--minutes", self.minutes, 0.0, MAX_MINUTES, low_open=True)
        _in_range("--scale", self.scale, 0.05, 2.0)
        _in_range("--fps", self.fps, 1.0, 120.0)
        if not (0 <= self.seed <= MAX_SEED):
            raise ParamError(f"expected --seed in [0, {MAX_SEED}], got {self.seed}")
        if not (1 <= self.drones <= MAX_DRONES):
            raise ParamError(f"expected --drones in [1, {MAX_DRONES}], got {self.drones}")
        if self.fleet and self.minutes * 60.0 < MIN_SORTIE_S:
            raise ParamError(
                f"expected --minutes of at least {MIN_SORTIE_S / 60:g} for a fleet (its shortest "
                f"sortie), got {self.minutes:g}"
            )
        if self.flight_id is not None:
            check_flight_id(self.flight_id, "--flight-id")
        if not (0 <= self.gcps <= MAX_GCPS):
            raise ParamError(f"expected --gcps in [0, {MAX_GCPS}], got {self.gcps}")
        _in_range("--gcp-noise-px", self.gcp_noise_px, 0.0, 100.0)
        check_paths(self)

    @property
    def fleet(self) -> bool:
        """Whether this runs a fleet (several drones, or random visits)."""
        return self.drones > 1 or self.route == RANDOM_ROUTE

    @property
    def render(self) -> bool:
        """Whether video is rendered (``fast`` when given, else the default rule)."""
        if self.fast is not None:
            return not self.fast
        return not (self.fleet or self.minutes > LONG_RUN_MIN)


def check_paths(p: SimulateParams) -> None:
    """Raise :class:`ParamError` for a missing or folder world/route file, or a bad ``out``."""
    _input_file("--world", "world", p.world)
    if p.route != RANDOM_ROUTE:
        _input_file("--route", "route", Path(p.route))
    check_out_dir(p.out, p.force)


def simulate(
    p: SimulateParams, on_progress: Callable[[int, int], None] | None = None
) -> FlightResult | FleetResult:
    """Check the paths again, build the world, and fly (see the module docstring).

    ``on_progress(done, total)`` counts frames for one drone, sorties for a fleet.
    """
    check_paths(p)
    world = load_world(p.world)
    if p.fleet:
        source: RouteSource | list[Route] = (
            RandomVisits(world.bounds_m, seed=p.seed)
            if p.route == RANDOM_ROUTE
            else [Route.from_file(p.route)]
        )
        fp = FleetParams(
            seed=p.seed,
            n_drones=p.drones,
            hours=p.minutes / 60.0,
            render=p.render,
            fps=p.fps,
            camera_scale=p.scale,
            id_prefix=p.flight_id,
        )
        fleet = run_fleet(world, source, fp, p.out, on_flight=on_progress, overwrite=p.force)
        for f in fleet.flights if p.gcps else ():
            write_flight_gcps(f.out_dir, GcpSimParams(p.gcps, p.gcp_noise_px, seed=p.seed))
        return fleet
    params = ScenarioParams(
        seed=p.seed,
        minutes=p.minutes,
        fps=p.fps,
        render=p.render,
        camera_scale=p.scale,
        flight_id=p.flight_id,
    )
    route = Route.from_file(p.route)
    res = run_flight(world, route, params, p.out, on_frame=on_progress, overwrite=p.force)
    if p.gcps:
        write_flight_gcps(res.out_dir, GcpSimParams(p.gcps, p.gcp_noise_px, seed=p.seed))
    return res


def _in_range(option: str, v: float, lo: float, hi: float, *, low_open: bool = False) -> None:
    ok = math.isfinite(v) and (v > lo if low_open else v >= lo) and v <= hi
    if not ok:
        span = f"({lo:g}, {hi:g}]" if low_open else f"[{lo:g}, {hi:g}]"
        raise ParamError(f"expected {option} in {span}, got {v:g}")


def _input_file(option: str, what: str, path: Path) -> None:
    if path.is_dir():
        raise ParamError(
            f"expected a {what} file (JSON or TOML) for {option}, got the folder {path}"
        )
    if not path.is_file():
        raise ParamError(f"expected a {what} file for {option}, got {path}, which does not exist")
