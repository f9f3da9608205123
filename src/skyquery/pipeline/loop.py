"""The closed loop: priorities → routes → fleet → process, round after round.

Each round:

1. **priorities**: the program's priority matrix (``priorities = Aggregate(rates,
   Priority)`` in ``parking.sky``) from the outputs of the last update, its latest row
   per cell; the first round (no outputs yet) surveys the region: every cell of the
   program's grid with the same prize;
2. **route**: the cells' centres and prizes become a
   :class:`~skyquery.routing.RoutingProblem` (each drone's flight time from its battery
   and the vehicle's power model, capped by ``max_route_s``), solved by
   :func:`skyquery.routing.solve`; each drone's route becomes a route file
   (``routes/round-NNNN/<drone>.json``);
3. **fly**: every route at once over MAVLink to the simulated vehicles
   (:mod:`skyquery.pipeline.loop_fleet`); the vehicles live for the whole loop, so a drone
   takes off from the pad it landed on, with the charge it has: never teleported;
4. **process**: the landed flight directories go into the store and the program's
   dataframes: with video, :func:`skyquery.pipeline.process.process_flights` (ingest,
   align, detect with the registered model, engine); without, ingest and the engine's
   update with the ``'groundtruth'`` source (the simulator's true objects with noise),
   every flight still flown over MAVLink.

**Resumable.** The loop's own state (:mod:`skyquery.pipeline.loop_state`) is written
atomically after the flights land and after they are processed; the store's stages are
resumable. A loop killed at any point and run again with the same folder processes the
flights that landed and were not processed, then goes on with the next round: no lost
and no duplicated rows.

**Events.** ``on_event(dict)`` receives the server's WebSocket events (``docs/api.md``):
``{"type": "drone", "drone": Drone}`` at each mission transition, ``{"type": "rows",
...}`` per dataframe after each update, and ``{"type": "loop", ...}`` at each round's
start and end.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skyquery.engine.dataframes.matrix import Matrix
from skyquery.engine.ops.detection import GROUNDTRUTH, GroundTruthParams
from skyquery.engine.project import Project, load_project
from skyquery.engine.runner import RunParams
from skyquery.errors import ParamError
from skyquery.fleet.clock import DEFAULT_START_S
from skyquery.fleet.fleet_run import FleetParams
from skyquery.fleet.mavlink import LinkParams
from skyquery.fleet.mission import DroneMission, MissionEvent, MissionParams, State
from skyquery.fleet.physics import VehicleParams
from skyquery.fleet.routefile import FlightPlan, plan_from_cells, write_route_file
from skyquery.geo.grid import Grid
from skyquery.pipeline.loop_engine import FootprintCache
from skyquery.pipeline.loop_fleet import LoopFleet, fly_round, start_loop_fleet
from skyquery.pipeline.loop_state import LoopState, load_state
from skyquery.pipeline.loop_truth import CityTruth, add_flight_truth
from skyquery.pipeline.process import ProcessParams, process_flights
from skyquery.routing import Cells, Drone, RoutingProblem, solve
from skyquery.sim.world import World, WorldParams

#: The program the loop runs when none is given.
DEFAULT_PROGRAM = Path(__file__).resolve().parents[3] / "examples" / "programs" / "parking.sky"
#: The priority dataframe the loop routes by.
PRIORITIES = "priorities"
FLIGHTS_DIR = "flights"
OUTPUTS_DIR = "outputs"
ROUTES_DIR = "routes"

#: ``progress(stage, done, total)``: "fly" (drones landed of the round), then the
#: process stages (``skyquery.pipeline.process.STAGES``), then "round" (rounds done).
LoopProgress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class LoopParams:
    """How the loop flies and processes.

    Parameters
    ----------
    drones : int
        Simulated drones (each on its own pad beside the world's).
    rounds, sim_hours : int or float or None
        Stop after this many rounds, or once the simulated clock is this many hours past
        the loop's start (the first reached; at least one must be given).
    speedup : float
        Simulated seconds per wall second.
    video : bool
        Render each flight's video and run the full chain (align, the registered
        detector); without, the ``'groundtruth'`` source with noise.
    models : mapping
        Model aliases (``car_model`` -> a registered model or ``'groundtruth'``).
    world_seed, agents_seed : int
        The simulated city and its agents.
    alt_m, speed_mps : float
        Survey height and speed.
    max_route_s : float
        The longest route the router plans (flight plus dwell, pad to pad).
    dwell_s : float
        Hover time over each cell.
    solve_time_s : float
        The router's budget per round.
    fps, video_scale : float
        The survey camera (video on).
    start_s : float
        The simulated clock's start (Unix seconds).
    precision_landing : bool
        The first drone lands on the world's marker with the simulated downward camera.
    vehicle, mission : VehicleParams, MissionParams
        The simulated vehicles and the missions' thresholds.
    groundtruth : GroundTruthParams
        The noise of the ``'groundtruth'`` source.
    process : ProcessParams or None
        Alignment and detection settings (video on); the models come from ``models``.
    telemetry_hz : float or None
        The rate of the vehicles' position, attitude and speed streams (None: their
        defaults, 10/10/4 Hz); fewer messages let a loaded machine keep a higher
        speed-up (the flights' truth logs, not the telemetry, give the poses).
    charger_radius_m : float
        The charging pad's radius. A landing on GPS ends about one GPS error (1.5 m RMS)
        from the pad's centre, so on the fleet's 1.5 m charger about a third of them miss
        it, and a drone that never charges sits out every later round; 4 m (the pads are
        10 m apart) catches them.
    score : tuple of str
        The program's matrices scored after each round against the simulator's true
        parked cars per cell (:mod:`skyquery.pipeline.loop_score`): the latest value of
        each cell; the ones the program does not have are skipped.
    """

    drones: int = 3
    rounds: int | None = None
    sim_hours: float | None = None
    speedup: float = 50.0
    video: bool = False
    models: Mapping[str, str] = field(default_factory=lambda: {"car_model": GROUNDTRUTH})
    world_seed: int = 0
    agents_seed: int = 0
    alt_m: float = 40.0
    speed_mps: float = 8.0
    max_route_s: float = 600.0
    dwell_s: float = 0.0
    solve_time_s: float = 1.0
    fps: float = 5.0
    video_scale: float = 0.5
    start_s: float = DEFAULT_START_S
    precision_landing: bool = False
    vehicle: VehicleParams = field(
        default_factory=lambda: VehicleParams(disarm_delay_s=0.0, ground_substep_s=1.0)
    )
    mission: MissionParams = field(default_factory=MissionParams)
    groundtruth: GroundTruthParams = field(
        default_factory=lambda: GroundTruthParams(jitter_m=0.3, miss_rate=0.05)
    )
    process: ProcessParams | None = None
    telemetry_hz: float | None = None
    score: tuple[str, ...] = ("raw", "counts")
    charger_radius_m: float = 4.0

    def __post_init__(self) -> None:
        if not (isinstance(self.drones, int) and 1 <= self.drones <= 16):
            raise ParamError(f"expected --drones in 1..16, got {self.drones!r}")
        if self.rounds is None and self.sim_hours is None:
            raise ParamError("expected --rounds N or --sim-hours H to stop the loop, got neither")
        if self.rounds is not None and not (isinstance(self.rounds, int) and self.rounds >= 1):
            raise ParamError(f"expected --rounds >= 1, got {self.rounds!r}")
        if self.sim_hours is not None and not (
            math.isfinite(self.sim_hours) and self.sim_hours > 0
        ):
            raise ParamError(f"expected --sim-hours > 0, got {self.sim_hours!r}")
        if not (math.isfinite(self.speedup) and 0.0 < self.speedup <= 1000.0):
            raise ParamError(f"expected --speedup in (0, 1000], got {self.speedup!r}")
        if not (math.isfinite(self.max_route_s) and self.max_route_s >= 30.0):
            raise ParamError(f"expected a longest route >= 30 s, got {self.max_route_s!r}")
        if not (5.0 <= self.alt_m <= 120.0):
            raise ParamError(f"expected a survey height in [5, 120] m, got {self.alt_m!r}")
        if not (0.5 <= self.speed_mps <= self.vehicle.max_speed_mps):
            raise ParamError(
                f"expected a survey speed in [0.5, {self.vehicle.max_speed_mps:g}] m/s, "
                f"got {self.speed_mps!r}"
            )
        if not (math.isfinite(self.dwell_s) and 0.0 <= self.dwell_s < self.max_route_s):
            raise ParamError(
                f"expected --dwell-s in [0, {self.max_route_s:g}) (shorter than a route), "
                f"got {self.dwell_s!r}"
            )
        if not (0.5 <= self.charger_radius_m <= 4.5):
            raise ParamError(
                f"expected a charger radius in [0.5, 4.5] m (pads 10 m apart), got "
                f"{self.charger_radius_m!r}"
            )
        if self.telemetry_hz is not None and not (
            math.isfinite(self.telemetry_hz) and 0.2 <= self.telemetry_hz <= 50.0
        ):
            raise ParamError(f"expected --telemetry-hz in [0.2, 50], got {self.telemetry_hz!r}")
        if not self.video:
            bad = {k: v for k, v in self.models.items() if v != GROUNDTRUTH}
            if bad:
                k, v = next(iter(bad.items()))
                raise ParamError(
                    f"expected --model {k}=groundtruth with --no-video (no video to detect "
                    f"on), got {k}={v}"
                )

    def fleet(self) -> FleetParams:
        """The fleet's settings (the links wait for a first heartbeat for at least 20 s
        of wall time, whatever the speed-up: a loaded machine is slow to start a link)."""
        link = LinkParams(connect_timeout_s=max(30.0, 20.0 * self.speedup))
        return FleetParams(speedup=self.speedup, seed=self.agents_seed, video=self.video,
                           video_scale=self.video_scale, fps=self.fps, vehicle=self.vehicle,
                           mission=self.mission, link=link,
                           charger_radius_m=self.charger_radius_m)  # fmt: skip


@dataclass
class LoopSummary:
    """What a loop run did (this run and the ones it resumed)."""

    rounds: int
    flights: int
    frames: int
    detections: int
    sim_s: float
    wall_s: float
    failed_missions: list[str]
    top_cells: list[dict[str, float]]
    rows: dict[str, int]
    spots_f1: float | None
    out: Path

    @property
    def speed(self) -> float:
        """Simulated seconds per wall second of this run."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else math.nan


def drone_names(n: int) -> list[str]:
    """``d1 … dn``."""
    return [f"d{k + 1}" for k in range(n)]


def read_priorities(outputs: Path) -> Matrix | None:
    """The priority matrix of the last update (None before the first)."""
    path = outputs / f"{PRIORITIES}.parquet"
    if not path.is_file():
        return None
    import pyarrow.parquet as pq

    return Matrix.from_arrow(pq.read_table(path))


def latest_per_cell(m: Matrix) -> tuple[np.ndarray, np.ndarray]:
    """``(cell ids, values)``: each observed cell's value at its latest time (NaN as 0)."""
    order = np.lexsort((np.nan_to_num(m.t, nan=-np.inf), m.cell_id))
    cid = m.cell_id[order]
    last = np.r_[cid[1:] != cid[:-1], True] if len(cid) else np.zeros(0, bool)
    return cid[last].astype(np.int64), np.nan_to_num(m.value[order][last], nan=0.0)


def cell_prizes(prio: Matrix | None, survey_grid: Grid) -> tuple[Grid, np.ndarray, np.ndarray]:
    """``(grid, cell ids, prizes)`` for the router.

    Each cell with a priority row gets its latest value (NaN as 0); a cell never observed
    (no row) gets the median of the observed priorities, so that the loop keeps exploring
    without abandoning the cells it knows to matter. Before any priority (or when every
    priority is 0) every cell of ``survey_grid`` gets prize 1: a survey.
    """
    if prio is None or len(prio) == 0 or not np.any(np.nan_to_num(prio.value) > 0):
        ids = np.arange(survey_grid.n_cells, dtype=np.int64)
        return survey_grid, ids, np.ones(len(ids))
    grid = prio.grid
    seen, prizes = latest_per_cell(prio)
    prizes = np.maximum(prizes, 0.0)
    unseen = np.setdiff1d(np.arange(grid.n_cells, dtype=np.int64), seen)
    ids = np.r_[seen, unseen]
    return grid, ids, np.r_[prizes, np.full(len(unseen), float(np.median(prizes)))]


def flight_time_s(battery_pct: float, p: LoopParams) -> float:
    """Flight time the battery allows above the missions' reserve at survey speed (with
    the climb and descent), capped by ``max_route_s``."""
    v = p.vehicle
    power_w = v.hover_power_w + v.drag_power_w_per_mps3 * p.speed_mps**3
    usable = max(battery_pct - p.mission.reserve_pct - 5.0, 0.0) / 100.0
    climb_s = p.alt_m / v.climb_mps + p.alt_m / v.descent_mps + 30.0
    return float(np.clip(usable * v.battery_wh * 3600.0 / power_w - climb_s, 0.0, p.max_route_s))


def plan_round(
    grid: Grid,
    ids: np.ndarray,
    prizes: np.ndarray,
    depot_xy_m: tuple[float, float],
    drones: list[Drone],
    p: LoopParams,
    seed: int,
) -> dict[str, tuple[list[int], list[tuple[float, float]]]]:
    """Each drone's cells (grid ids, in visiting order) and their centres."""
    x, y = grid.id_centre_m(ids)
    cells = Cells.from_columns(ids=ids, x_m=x, y_m=y, prize=prizes,
                               dwell_s=np.full(len(ids), p.dwell_s))  # fmt: skip
    prob = RoutingProblem(depot_xy_m=depot_xy_m, drones=tuple(drones), cells=cells)
    plan = solve(prob, time_limit_s=p.solve_time_s, seed=seed)
    out: dict[str, tuple[list[int], list[tuple[float, float]]]] = {}
    for r in plan.routes:
        k = np.asarray(r.cells, dtype=np.int64)
        if len(k) == 0:
            continue
        out[drones[r.drone].name] = (
            [int(c) for c in ids[k]],
            [(float(a), float(b)) for a, b in zip(x[k], y[k], strict=True)],
        )
    return out


def drone_event(ev: MissionEvent) -> dict[str, Any]:
    """A mission transition as the server's ``drone`` event (``docs/api.md``)."""
    d = ev.to_dict()
    pct = d.get("battery_pct")
    return {
        "type": "drone",
        "drone": {
            "id": ev.drone,
            "state": ev.state,
            "t": ev.t_s,
            "lon": d.get("lon"),
            "lat": d.get("lat"),
            "alt_m": d.get("alt_m"),
            "battery_frac": None if pct is None else pct / 100.0,
            "message": ev.reason,
        },
    }


class ClosedLoop:
    """One loop over a store and a folder (see the module docstring).

    ``out`` holds ``loop.json``, ``flights/<drone>/<flight id>/``, ``routes/`` and the
    program's ``outputs/``.
    """

    def __init__(
        self,
        store: Path,
        out: Path,
        params: LoopParams,
        *,
        program: Path | None = None,
        on_event: Callable[[dict[str, Any]], None] | None = None,
        progress: LoopProgress | None = None,
        on_mission: Callable[[str, DroneMission, LoopFleet], None] | None = None,
        output_formats: Sequence[str] | None = None,
    ) -> None:
        self.store, self.out, self.p = Path(store), Path(out), params
        self.program = Path(program) if program is not None else DEFAULT_PROGRAM
        self.project: Project = load_project([self.program])
        self.world = World(WorldParams(seed=params.world_seed))
        self.city = CityTruth(self.world, params.agents_seed)
        self.names = drone_names(params.drones)
        self.emit = on_event or (lambda ev: None)
        self.tick = progress or (lambda stage, k, n: None)
        self.on_mission = on_mission
        self.run_params = RunParams(bounds_m=self.world.bounds_m, models=dict(params.models))
        self._footprints = FootprintCache()
        if output_formats is not None:  # the server's demo serves GeoJSON and CSV too
            self.run_params = RunParams(bounds_m=self.world.bounds_m, models=dict(params.models),
                                        formats=tuple(output_formats))  # fmt: skip
        self._stop_requested = threading.Event()
        self.settings = {
            "drones": params.drones,
            "program": self.program.read_text(encoding="utf-8"),
            "video": params.video,
            "models": dict(params.models),
            "world_seed": params.world_seed,
            "agents_seed": params.agents_seed,
        }

    # --------------------------------------------------------------------- the loop

    def run(self) -> LoopSummary:
        """Run rounds until ``rounds`` or ``sim_hours`` is reached; the summary."""
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / OUTPUTS_DIR).mkdir(exist_ok=True)
        st = load_state(self.out, self.settings, self.p.start_s)
        wall0, sim0 = time.monotonic(), st.sim_t_s
        failed: list[str] = []
        self._process_pending(st)  # landed before a kill, not processed yet
        fleet = start_loop_fleet(self.names, self.world.region, self._pads(), self.p.fleet(),
                                 st.sim_t_s, telemetry_hz=self.p.telemetry_hz)  # fmt: skip
        try:
            while not self._finished(st):
                failed += self._round(st, fleet)
        finally:
            fleet.stop()
        return self._summary(st, time.monotonic() - wall0, st.sim_t_s - sim0, failed)

    def request_stop(self) -> None:
        """Stop after the round in flight (from any thread; the server's demo on Ctrl-C)."""
        self._stop_requested.set()

    def _finished(self, st: LoopState) -> bool:
        if self._stop_requested.is_set():
            return True
        p = self.p
        if p.rounds is not None and st.rounds_done >= p.rounds:
            return True
        return p.sim_hours is not None and st.sim_t_s - p.start_s >= p.sim_hours * 3600.0

    def _pads(self) -> list[tuple[float, float]]:
        """Pad i, ``pad_spacing_m * i`` east of the world's pad (where ``fly_fleet`` puts
        them), as lon/lat."""
        px, py = self.world.pad_center_m
        dx = self.p.fleet().pad_spacing_m
        n = len(self.names)
        lon, lat = self.world.region.to_lonlat([px + dx * i for i in range(n)], [py] * n)
        return [(float(a), float(b)) for a, b in zip(lon, lat, strict=True)]

    def _round(self, st: LoopState, fleet: LoopFleet) -> list[str]:
        """Plan, fly and process one round; the missions that failed (one line each)."""
        k = st.rounds_done + 1
        wall0 = time.monotonic()
        t0 = fleet.clock.now_s()
        self.emit({"type": "loop", "event": "round_start", "round": k, "t": t0})
        plans = self._plans(k, fleet)
        failed: list[str] = []
        dirs: list[Path] = []
        if plans:
            landed = [0]

            def on_ev(ev: MissionEvent) -> None:
                self.emit(drone_event(ev))
                if ev.state == State.IDLE.value and ev.previous != State.IDLE.value:
                    landed[0] += 1
                    self.tick("fly", landed[0], len(plans))

            self.tick("fly", 0, len(plans))
            hook = None
            if self.on_mission is not None:
                cb = self.on_mission

                def hook(name: str, m: DroneMission) -> None:
                    cb(name, m, fleet)

            results = fly_round(fleet, plans, self.out / FLIGHTS_DIR, self.p.fleet(),
                                world=self.world if self.p.video else None,
                                precision_landing=self.p.precision_landing, on_event=on_ev,
                                on_start=hook)  # fmt: skip
            for r in results:
                if r.state is State.FAILED:
                    failed.append(f"{r.drone}: {r.reason}")
                if r.flight_dir is None:
                    continue
                if has_frames(Path(r.flight_dir)):
                    dirs.append(Path(r.flight_dir))
                else:  # landed without recording (its RTL began before the survey)
                    st.empty.append(self._rel(Path(r.flight_dir)))
                    failed.append(f"{r.drone}: flight {Path(r.flight_dir).name} recorded "
                                  "no frames")  # fmt: skip
            for d in dirs:
                add_flight_truth(d, self.city)
            st.flights += [self._rel(d) for d in dirs]
            st.round_flown = k
            st.sim_t_s = fleet.clock.now_s()
            st.save(self.out)  # landed: a kill from here on processes them on restart
        else:
            fleet.clock.sleep(60.0)  # nothing worth flying: wait a minute of simulated time
        fly_wall_s = time.monotonic() - wall0
        rows = self._process(st, dirs)
        st.rounds_done = k
        st.sim_t_s = fleet.clock.now_s()
        st.rounds.append({"round": k, "t0_s": t0, "t1_s": st.sim_t_s, "flights": len(dirs),
                          "cells": {n: [w.cell for w in pl.waypoints] for n, pl in
                                    ((pl.drone, pl) for pl in plans)},
                          "failed": failed, "rows": rows, "fly_wall_s": fly_wall_s,
                          "wall_s": time.monotonic() - wall0,
                          "error": self._score(st.sim_t_s)})  # fmt: skip
        st.save(self.out)
        self.emit({"type": "loop", "event": "round_end", "round": k, "t": st.sim_t_s,
                   "flights": len(dirs), "failed": failed})  # fmt: skip
        self.tick("round", k, self.p.rounds or 0)
        return failed

    def _plans(self, k: int, fleet: LoopFleet) -> list[FlightPlan]:
        """This round's route files, from the last priorities (or a survey)."""
        survey = Grid.covering(self.world.bounds_m, self._cell_m())
        grid, ids, prizes = cell_prizes(read_priorities(self.out / OUTPUTS_DIR), survey)
        drones = []
        for i, name in enumerate(self.names):
            x, y, _ = (float(c) for c in fleet.vehicles[i].true_position_enu_m())
            pct = float(fleet.vehicles[i].battery.remaining_pct)
            budget = flight_time_s(pct, self.p)
            if pct >= self.p.mission.min_start_pct and budget > 0:
                drones.append(Drone(name, x, y, battery_s=budget, speed_mps=self.p.speed_mps))
        if not drones:
            return []
        depot = self.world.pad_center_m
        routes = plan_round(grid, ids, prizes, (float(depot[0]), float(depot[1])), drones,
                            self.p, seed=k)  # fmt: skip
        folder = self.out / ROUTES_DIR / f"round-{k:04d}"
        plans = []
        for name, (cids, xy) in routes.items():
            lon, lat = fleet.pads_lonlat[self.names.index(name)]
            px, py = self.world.region.to_local([lon], [lat])
            plan = plan_from_cells(name, self.world.region, self.p.alt_m, self.p.speed_mps,
                                   (float(px[0]), float(py[0])), xy, cids,
                                   [self.p.dwell_s] * len(cids))  # fmt: skip
            write_route_file(plan, folder / f"{name}.json")
            plans.append(plan)
        return plans

    def _score(self, t_s: float) -> dict[str, float]:
        """The program's count matrices against the true parked cars at ``t_s``
        (:func:`skyquery.pipeline.loop_score.counts_errors`)."""
        from skyquery.pipeline.loop_score import counts_errors

        grid = Grid.covering(self.world.bounds_m, self._cell_m())
        return counts_errors(self.out / OUTPUTS_DIR, self.city, grid, t_s, self.p.score)

    def _cell_m(self) -> float:
        """The grid cell of the priority matrix (the program's ``ToMatrix`` cell)."""
        from skyquery.engine.plan import plan_project

        for node in plan_project(self.project).nodes:
            if node.op == "ToMatrix":
                cell = node.params.cell
                if cell is not None:
                    return float(cell)
        return self.run_params.cell_m

    # ------------------------------------------------------------------ processing

    def _process_pending(self, st: LoopState) -> None:
        """Finish the round a kill interrupted: its flights that landed (recorded or only
        on disk) are processed and the round counts as done; the clock resumes after
        the last of them, so no simulated time (or flight id) is used twice."""
        folder = self.out / FLIGHTS_DIR
        on_disk = [d for d in folder.glob("*/*") if (d / "flight.json").is_file()
                   and self._rel(d) not in set(st.empty) and has_frames(d)]  # fmt: skip
        on_disk.sort(key=lambda d: d.name.rsplit("-", 1)[-1])
        done = set(st.processed)
        todo = [d for d in on_disk if self._rel(d) not in done]
        if not todo and st.round_flown <= st.rounds_done:
            return
        for d in todo:
            if self._rel(d) not in st.flights:
                add_flight_truth(d, self.city)
                st.flights.append(self._rel(d))
            st.sim_t_s = max(st.sim_t_s, _last_t_s(d))
        k = st.rounds_done + 1
        st.round_flown = k
        rows = self._process(st, todo)
        st.rounds_done = k
        st.rounds.append({"round": k, "t0_s": None, "t1_s": st.sim_t_s, "flights": len(todo),
                          "cells": {}, "failed": [], "rows": rows, "wall_s": 0.0,
                          "resumed": True, "error": self._score(st.sim_t_s)})  # fmt: skip
        st.save(self.out)

    def _process(self, st: LoopState, dirs: list[Path]) -> dict[str, int]:
        """Put ``dirs`` into the store and update the program; rows per dataframe."""
        outputs = self.out / OUTPUTS_DIR
        if self.p.video:
            params = self.p.process or ProcessParams()
            params = ProcessParams(method=params.method, scale=params.scale,
                                   align_sample_fps=params.align_sample_fps,
                                   detect_sample_fps=params.detect_sample_fps,
                                   models=dict(self.p.models),
                                   detect_batch=params.detect_batch)  # fmt: skip
            report = process_flights(dirs, self.store, params=params, project=self.project,
                                     out=outputs, run_params=self.run_params,
                                     groundtruth=self.p.groundtruth,
                                     progress=self.tick)  # fmt: skip
            frames = report.outputs
            bad = [f.error for f in report.failed if f.error]
        else:
            frames, bad = self._run_dirs(st, dirs), []
        st.processed += [self._rel(d) for d in dirs]
        rows = {name: len(fr) for name, fr in frames.items()}
        for name, n in rows.items():
            self.emit({"type": "rows", "program": self.program.stem, "dataframe": name,
                       "rows": n, "t": st.sim_t_s})  # fmt: skip
        if bad:
            self.emit({"type": "loop", "event": "process_errors", "errors": bad})
        return rows

    def _run_dirs(self, st: LoopState, dirs: list[Path]) -> dict[str, Any]:
        """Video off: the engine's update over every flight flown so far that its state
        has not seen (:func:`skyquery.pipeline.loop_engine.run_flight_dirs`)."""
        from skyquery.pipeline.loop_engine import run_flight_dirs

        done = set(st.processed)
        new = [d for d in dirs if self._rel(d) not in done]
        if not new and not done:
            return {}
        frames, _ = run_flight_dirs(self.project, self.store, self.out / OUTPUTS_DIR, new,
                                    self.world.region, self.run_params, self.p.groundtruth,
                                    lambda k, n: self.tick("engine", k, n),
                                    seen=[self.out / f for f in st.processed],
                                    cache=self._footprints)  # fmt: skip
        return frames

    def _rel(self, d: Path) -> str:
        return Path(d).resolve().relative_to(self.out.resolve()).as_posix()

    # --------------------------------------------------------------------- summary

    def _summary(
        self, st: LoopState, wall_s: float, sim_s: float, failed: list[str]
    ) -> LoopSummary:
        from skyquery.store import Catalog
        from skyquery.store.queries import count_rows

        with Catalog.open(self.store) as cat:
            frames = count_rows(cat, "frames")
            detections = count_rows(cat, "detections")
        prio = read_priorities(self.out / OUTPUTS_DIR)
        top: list[dict[str, float]] = []
        if prio is not None and len(prio):
            ids, prizes = latest_per_cell(prio)
            order = np.argsort(-prizes, kind="stable")[:5]
            x, y = prio.grid.id_centre_m(ids[order])
            top = [{"cell": int(ids[o]), "x_m": float(a), "y_m": float(b),
                    "priority": float(prizes[o])}
                   for o, a, b in zip(order, x, y, strict=True)]  # fmt: skip
        rows = dict(st.rounds[-1]["rows"]) if st.rounds else {}
        if not self.p.video:
            frames = sum(self._truth_frames(f) for f in st.processed)
            detections = rows.get("cars", 0)
        return LoopSummary(st.rounds_done, len(st.processed), frames, detections, sim_s,
                           wall_s, failed, top, rows, self._spots_f1(), self.out)  # fmt: skip

    def _truth_frames(self, rel: str) -> int:
        from skyquery.flight.groundtruth import groundtruth_dir, read_footprints

        return len(read_footprints(groundtruth_dir(self.out / rel)))

    def _spots_f1(self) -> float | None:
        """Spots F1 of the ``spots`` matrix against the world's true parking spots (a
        cell is a true spot cell when a spot's centre lies in it), or None without one."""
        path = self.out / OUTPUTS_DIR / "spots.parquet"
        if not path.is_file():
            return None
        import pyarrow.parquet as pq

        spots = Matrix.from_arrow(pq.read_table(path))
        pred = set(spots.cell_id[np.nan_to_num(spots.value) > 0].tolist())
        centres = np.array([s.centroid.coords[0] for s in self.world.plan.spots])
        if not len(centres):
            return None
        true = set(spots.grid.cell_id(centres[:, 0], centres[:, 1]).tolist())
        seen = self._seen_cells(spots.grid)
        true &= seen
        if not pred and not true:
            return None
        tp = len(pred & true)
        prec = tp / len(pred) if pred else 0.0
        rec = tp / len(true) if true else 0.0
        return 2 * prec * rec / (prec + rec) if prec + rec > 0 else 0.0

    def _seen_cells(self, grid: Grid) -> set[int]:
        """Cells whose centre some processed flight's footprint covered."""
        raw = self.out / OUTPUTS_DIR / "raw.parquet"
        if not raw.is_file():
            return set(range(grid.n_cells))
        import pyarrow.parquet as pq

        m = Matrix.from_arrow(pq.read_table(raw))
        return set(m.cell_id.tolist())


def has_frames(flight_dir: Path) -> bool:
    """Whether a landed flight recorded a true pose (a mission that returned before its
    survey began uploads a flight with none: nothing to process)."""
    from skyquery.flight.groundtruth import POSES_CSV, groundtruth_dir, read_poses

    gt = groundtruth_dir(flight_dir)
    return (gt / POSES_CSV).is_file() and len(read_poses(gt)) > 0


def _last_t_s(flight_dir: Path) -> float:
    """The last true pose's time of a landed flight."""
    from skyquery.flight.groundtruth import groundtruth_dir, read_poses

    t = read_poses(groundtruth_dir(flight_dir)).t
    return float(t[-1]) if len(t) else -math.inf


def check_loop_out(out: Path) -> None:
    """Refuse a ``--out`` the loop may not write: a file, or a non-empty folder that is not
    a loop's (no ``loop.json``)."""
    from skyquery.pipeline.loop_state import STATE_JSON

    p = Path(out)
    if p.exists() and not p.is_dir():
        raise ParamError(f"expected a folder for --out, got the file {p}")
    if p.is_dir() and any(p.iterdir()) and not (p / STATE_JSON).is_file():
        raise ParamError(
            f"expected --out to be new, empty or a loop's folder (with {STATE_JSON}), got {p}, "
            "which holds other files"
        )


def run_loop(
    store: Path,
    out: Path,
    params: LoopParams,
    *,
    program: Path | None = None,
    on_event: Callable[[dict[str, Any]], None] | None = None,
    progress: LoopProgress | None = None,
) -> LoopSummary:
    """Run the closed loop (see the module docstring); the summary."""
    return ClosedLoop(store, out, params, program=program, on_event=on_event,
                      progress=progress).run()  # fmt: skip
