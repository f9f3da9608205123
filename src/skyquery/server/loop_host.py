"""The closed loop hosted inside the server's process: what ``skyquery demo`` serves.

DuckDB allows one writing process per file. The server already owns its store (``docs/api.md``,
"Who owns the store"), so the loop runs **in the server's process**, on a thread of its own
(:class:`LoopHost`): it writes the store through its own connections to the one DuckDB
database that process holds open, while the API reads beside it on cursors of the server's
connection (MVCC snapshots, never under a Python lock). No second process ever opens the
file, so nothing waits on DuckDB's file lock and nothing reads a stale copy.

The host turns what the loop does into what the UI shows:

* **drones**: every vehicle's true position, heading and battery, sampled
  :attr:`LoopHostParams.position_hz` times a wall second while the loop runs, with its mission
  state (from the loop's ``drone`` events) and its round's route: ``drone`` events on the
  hub, and ``/api/drones``; each transition's reason goes into the drone's mission log;
* **flights**: each landed flight directory, as it lands (``flight`` events, and
  ``/api/flights`` through :class:`~skyquery.server.flightdirs.FlightDirs` when there is no
  video to ingest);
* **dataframes**: the program's outputs folder is attached to the server's
  :class:`~skyquery.server.dataframes.Dataframes` under the program's name; after every
  update the index is written and a ``rows`` event per dataframe says how many rows are new;
* **jobs**: each round is a job of kind ``loop`` (tracked, not queued), with the stage it is
  in (``fly``: drones landed of those flying; ``engine``: flights processed) as progress;
* **the map**: the simulated city's region and its layers (roads, crosswalks, cycle lanes,
  parking stalls) are attached to the tile renderer, so the basemap shows the city.

Example
-------
>>> host = LoopHost(app.state.server, app.state.tiles, store, out, LoopParams(rounds=3))
>>> host.start()                                  # doctest: +SKIP
>>> host.stop(timeout_s=30.0)                     # doctest: +SKIP
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from skyquery.errors import ParamError, SkyQueryError
from skyquery.server.context import ServerContext
from skyquery.server.events import DroneState
from skyquery.server.jobs import Job
from skyquery.server.tiles import TileRenderer

log = logging.getLogger("skyquery.server")


@dataclass(frozen=True)
class LoopHostParams:
    """How often the host samples the drones.

    ``position_hz`` is samples per wall second while the loop runs; an unchanged drone is
    sent again at least every ``keepalive_s`` wall seconds.
    """

    position_hz: float = 4.0
    keepalive_s: float = 5.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.position_hz) and 0.1 <= self.position_hz <= 50.0):
            raise ParamError(f"expected position_hz in [0.1, 50], got {self.position_hz!r}")
        if not (math.isfinite(self.keepalive_s) and self.keepalive_s > 0):
            raise ParamError(f"expected keepalive_s > 0, got {self.keepalive_s!r}")


@dataclass
class _Drone:
    """What the host knows of one drone between samples."""

    state: str = "idle"
    route_lonlat: list[tuple[float, float]] = field(default_factory=list)
    last: tuple[Any, ...] | None = None
    sent_wall_s: float = -math.inf


class LoopHost:
    """The closed loop on a thread of the server's process (see the module docstring)."""

    def __init__(
        self,
        ctx: ServerContext,
        tiles: TileRenderer,
        store: Path,
        out: Path,
        params: Any,  # skyquery.pipeline.loop.LoopParams
        *,
        program: Path | None = None,
        host: LoopHostParams | None = None,
        on_line: Callable[[str], None] | None = None,
    ) -> None:
        from skyquery.engine.outputs import OUTPUT_FORMATS
        from skyquery.engine.plan import PlanParams, plan_project
        from skyquery.engine.runner import kinds
        from skyquery.pipeline.loop import ClosedLoop
        from skyquery.server.runs import priority_names

        self.ctx, self.tiles, self.out = ctx, tiles, Path(out)
        self.hp = host or LoopHostParams()
        self.say = on_line or (lambda line: None)
        self.loop = ClosedLoop(store, out, params, program=program, on_event=self._on_event,
                               progress=self._on_progress, on_mission=self._on_mission,
                               output_formats=OUTPUT_FORMATS)  # fmt: skip
        self.program = self.loop.program.stem
        plan = plan_project(
            self.loop.project, PlanParams(default_cell_m=self.loop.run_params.cell_m)
        )
        self._kinds = {n: k.__name__ for n, k in kinds(plan).items()}
        self._priorities = priority_names(plan)
        self._lock = threading.Lock()
        self._drones: dict[str, _Drone] = {n: _Drone() for n in self.loop.names}
        self._fleet: Any = None
        self._rows: dict[str, int] = {}
        self._flights: set[str] = set()
        self._job: Job | None = None
        self._round = 0
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._prepared = False
        #: The loop's summary once it finished, or the one-line error it stopped with.
        self.summary: Any = None
        self.error: str | None = None

    # ----- start and stop -----------------------------------------------------------
    def prepare(self) -> None:
        """Show the city (its region and layers), the program and its outputs folder; the
        loop does not fly yet (:meth:`start` calls this when it was not called)."""
        from skyquery.pipeline.loop import OUTPUTS_DIR
        from skyquery.sim.layers import write_layers

        if self._prepared:
            return
        layers = self.ctx.cache_dir / "loop-layers" / self.loop.world.region.name
        write_layers(self.loop.world, layers)
        self.tiles.attach_region(self.loop.world.region, layers)
        self.ctx.dataframes.attach(self.program, self.out / OUTPUTS_DIR)
        self.ctx.programs.save(self.program, self.loop.program.read_text(encoding="utf-8"))
        self.ctx.bump()
        self._prepared = True

    def start(self) -> None:
        """Run the loop and the drones' sampler, each on a thread of its own."""
        if self._threads:
            raise ParamError("expected a loop host that has not started, got one started")
        self.prepare()
        for name, target in (("skyquery-loop", self._run), ("skyquery-loop-drones", self._sample)):
            t = threading.Thread(target=target, name=name, daemon=True)
            self._threads.append(t)
            t.start()

    @property
    def running(self) -> bool:
        """Whether the loop's thread is still going."""
        return bool(self._threads) and self._threads[0].is_alive()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until the loop ends (True) or ``timeout_s`` passes (False)."""
        if not self._threads:
            return True
        self._threads[0].join(timeout_s)
        return not self._threads[0].is_alive()

    def stop(self, timeout_s: float = 60.0) -> bool:
        """Ask the loop to stop after the round in flight and wait up to ``timeout_s`` for
        it; True when it stopped (False: it is still flying, and a daemon thread)."""
        self.loop.request_stop()
        done = self.wait(timeout_s)
        self._stop.set()
        for t in self._threads[1:]:
            t.join(timeout=2.0)
        return done

    def _run(self) -> None:
        try:
            self.summary = self.loop.run()
        except SkyQueryError as e:
            self.error = str(e).splitlines()[0]
            self.say(f"the loop stopped: {self.error}")
        except Exception as e:  # a bug: the server stays up and says so
            log.exception("the demo's loop failed")
            self.error = f"internal error ({type(e).__name__}): this is a bug"
            self.say(f"the loop stopped: {self.error}")
        finally:
            with self._lock:
                job = self._job
                self._job = None
            if job is not None:
                self.ctx.jobs.finish(job, error=self.error or "the loop stopped mid-round")
            self._stop.set()

    # ----- the loop's callbacks (on the loop's and the missions' threads) -----------
    def _on_mission(self, name: str, mission: Any, fleet: Any) -> None:
        i = fleet.names.index(name)
        pad = fleet.pads_lonlat[i]
        route = [pad, *((w.lon, w.lat) for w in mission.plan.waypoints), pad]
        with self._lock:
            self._fleet = fleet
            self._drones[name].route_lonlat = [(float(a), float(b)) for a, b in route]
        self._publish(i)

    def _on_event(self, ev: dict[str, Any]) -> None:
        kind = ev.get("type")
        if kind == "drone":
            d = ev["drone"]
            with self._lock:
                self._drones[d["id"]].state = str(d["state"])
                fleet = self._fleet
            if d.get("message"):
                self.ctx.hub.log_drone(d["id"], float(d["t"]), str(d["state"]), str(d["message"]))
            if fleet is not None:
                self._publish(fleet.names.index(d["id"]))
            if d["state"] == "idle":
                self._add_flights()
        elif kind == "rows":
            self._on_rows(ev)
        elif kind == "loop":
            self._on_round(ev)
            self.ctx.hub.publish(ev)

    def _on_progress(self, stage: str, done: int, total: int) -> None:
        with self._lock:
            job = self._job
        if job is not None and stage != "round":
            self.ctx.jobs.progress(job, done, total, stage)

    def _on_round(self, ev: dict[str, Any]) -> None:
        if ev.get("event") == "round_start":
            self._round = int(ev["round"])
            job = self.ctx.jobs.track("loop", self.program)
            with self._lock:
                self._job = job
        elif ev.get("event") == "round_end":
            self._add_flights()
            with self._lock:
                ended, self._job = self._job, None
            if ended is not None:
                result = {"round": ev.get("round"), "flights": ev.get("flights", 0),
                          "failed": list(ev.get("failed", []))}  # fmt: skip
                self.ctx.jobs.finish(ended, result=result)
            with self._lock:
                rows = dict(self._rows)
            shown = ", ".join(f"{k} {v}" for k, v in rows.items() if k in self._priorities
                              or self._kinds.get(k) == "Matrix")  # fmt: skip
            failed = list(ev.get("failed", []))
            lost = f", {len(failed)} failed" if failed else ""
            self.say(f"round {ev.get('round')}: {ev.get('flights', 0)} flights landed{lost}; "
                     f"rows: {shown or 'none'}")  # fmt: skip

    def _on_rows(self, ev: dict[str, Any]) -> None:
        name, rows = str(ev["dataframe"]), int(ev["rows"])
        with self._lock:
            before = self._rows.get(name, 0)
            self._rows[name] = rows
            index = {n: {"type": self._kinds.get(n, "Frame"), "rows": r,
                         "priority": n in self._priorities}
                     for n, r in self._rows.items()}  # fmt: skip
        self.ctx.dataframes.write_index(self.program, index)
        if self.loop.p.video:
            # Ingested and aligned flights change the tiles and the flight list; the outputs
            # alone do not (their files are cached by modification time), and a bump would
            # send every tile back to a cold render while the map is being read.
            self.ctx.bump()
        self.ctx.hub.publish_rows(self.program, name, rows, rows - before, ev.get("t"))

    def _add_flights(self) -> None:
        """Show every landed flight directory not shown yet (one ``flight`` event each)."""
        from skyquery.pipeline.loop import FLIGHTS_DIR

        for d in sorted((self.out / FLIGHTS_DIR).glob("*/*")):
            if d.name in self._flights or not (d / "flight.json").is_file():
                continue
            try:
                flight = self.ctx.flight_dirs.add(d)
            except SkyQueryError as e:  # a half-written directory: the next landing retries
                log.debug("flight %s not shown yet: %s", d, e)
                continue
            self._flights.add(d.name)
            self.ctx.hub.publish({"type": "flight", "flight": flight})

    # ----- the drones' positions --------------------------------------------------------
    def _sample(self) -> None:
        period_s = 1.0 / self.hp.position_hz
        while not self._stop.wait(period_s):
            with self._lock:
                fleet = self._fleet
            if fleet is None:
                continue
            for i in range(len(fleet.names)):
                self._publish(i)

    def _publish(self, i: int) -> None:
        """Publish vehicle ``i``'s state when it changed or the keep-alive is due."""
        with self._lock:
            fleet = self._fleet
        if fleet is None:
            return
        v, name = fleet.vehicles[i], fleet.names[i]
        x, y, z = (float(c) for c in v.true_position_enu_m())
        lon, lat = v.region.to_lonlat([x], [y])
        yaw_deg = (90.0 - math.degrees(v.attitude.yaw_rad)) % 360.0
        battery = min(max(v.battery.remaining_pct / 100.0, 0.0), 1.0)
        with self._lock:
            d = self._drones[name]
            now = time.monotonic()
            key = (round(x, 1), round(y, 1), round(z, 1), round(yaw_deg), round(battery, 3),
                   d.state)  # fmt: skip
            if key == d.last and now - d.sent_wall_s < self.hp.keepalive_s:
                return
            d.last, d.sent_wall_s = key, now
            state = DroneState(id=name, state=d.state, t=float(fleet.clock.now_s()),
                               lon=float(lon[0]), lat=float(lat[0]), alt_m=z,
                               yaw_deg=yaw_deg, battery_frac=battery,
                               route_lonlat=tuple(d.route_lonlat))  # fmt: skip
        self.ctx.hub.publish_drone(state)
