"""The apps bench's whole chain: rendered video → alignment → trained detectors → engine.

:func:`render_flights` flies one drone round a district of the simulated city (the block
around the landing pad, its four streets) with video on, sortie after sortie.
:func:`run_chain` takes those flights through ``skyquery process``
(:func:`skyquery.pipeline.process.process_flights`: ingest, the chosen aligner at a
processing scale, the demo's trained car and pedestrian detectors, the programs'
incremental update) into a fresh store, and times each stage: an in-process executor
(:class:`TimedInProcess`) times each alignment and each detection job, and the engine's
progress ticks time its update. Called again with more flights on the same store, it
carries on (the store's stages are resumable): the grid of aligners is scored on the
first flights, the fast method on all of them, with one alignment of the first flights.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from _common import StageClock
from skyquery.engine.dataframes import Frame
from skyquery.engine.project import Project
from skyquery.engine.runner import RunParams
from skyquery.pipeline.executors import Future, InProcess
from skyquery.pipeline.process import ProcessParams, process_flights
from skyquery.sim.agents import AgentsParams
from skyquery.sim.drone import DroneParams, Route
from skyquery.sim.fleet import FleetParams, run_fleet
from skyquery.sim.world import World
from skyquery.store import Catalog
from skyquery.store.models import register_model

#: The programs' model names and the demo model class each is served by.
MODEL_CLASSES = {"car_model": "car", "ped_model": "pedestrian"}


@dataclass(frozen=True)
class ChainConfig:
    """One aligner at one processing scale (``direct`` ignores the scale)."""

    method: str
    scale: float

    @property
    def label(self) -> str:
        """``method@scale``, as the tables and the JSON name it."""
        return self.method if self.method == "direct" else f"{self.method}@{self.scale:g}"


@dataclass
class TimedInProcess:
    """The in-process executor, timing each job: seconds summed per job function."""

    name: str = "inprocess"
    seconds: dict[str, float] = field(default_factory=lambda: defaultdict(float))
    _inner: InProcess = field(default_factory=InProcess)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        """Run ``fn(*args)`` now; add its time to ``seconds[fn.__name__]``."""
        t0 = time.perf_counter()
        fut = self._inner.submit(fn, *args)
        self.seconds[fn.__name__] += time.perf_counter() - t0
        return fut

    def close(self) -> None:
        """Nothing to release."""
        self._inner.close()


def district_route(world: World, loops: int) -> Route:
    """``loops`` rounds of the four streets around the block that holds the landing pad.

    The rectangle runs along the centre lines of the nearest north-south roads west and
    east of the pad and the nearest east-west roads south and north of it.
    """
    px, py = world.pad_center_m
    ns = sorted(r.center_m for r in world.plan.roads if r.axis == "ns")
    ew = sorted(r.center_m for r in world.plan.roads if r.axis == "ew")
    x0, x1 = max([x for x in ns if x < px], default=ns[0]), min([x for x in ns if x > px],
                                                                 default=ns[-1])  # fmt: skip
    y0, y1 = max([y for y in ew if y < py], default=ew[0]), min([y for y in ew if y > py],
                                                                 default=ew[-1])  # fmt: skip
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    return Route(np.asarray(corners * loops + [corners[0]], dtype=np.float64))


@dataclass(frozen=True)
class VideoSetup:
    """The rendered flights: one drone, ``flights`` sorties of ``flight_minutes``.

    The streets are busy (``crossings_per_h`` and ``cycle_stops_per_h`` over the whole
    city), so that a few minutes round one block see jaywalkers and cars stopped in the
    cycle lanes.
    """

    flights: int = 4
    flight_minutes: float = 1.5
    fps: float = 5.0
    camera_scale: float = 0.5
    speed_mps: float = 6.0
    recharge_minutes: float = 0.5
    crossings_per_h: float = 20000.0
    cycle_stops_per_h: float = 3000.0
    fleet_seed: int = 1


def render_flights(world: World, v: VideoSetup, out: Path) -> list[Path]:
    """Fly and render the sorties (a fresh fleet folder at ``out``); their directories."""
    traj_s = v.flight_minutes * 60.0
    loops = int(traj_s * v.speed_mps / 400.0) + 2  # more than a sortie flies: it is cut
    fp = FleetParams(
        seed=v.fleet_seed, n_drones=1, render=True, fps=v.fps, camera_scale=v.camera_scale,
        hours=(v.flights * (v.flight_minutes + v.recharge_minutes)) / 60.0,
        sortie_max_minutes=v.flight_minutes, recharge_minutes=v.recharge_minutes,
        drone=DroneParams(speed_mps=v.speed_mps),
        agents=AgentsParams(seed=v.fleet_seed, crossings_per_h=v.crossings_per_h,
                            cycle_stops_per_h=v.cycle_stops_per_h),
    )  # fmt: skip
    res = run_fleet(world, [district_route(world, loops)], fp, out, overwrite=True)
    return [f.out_dir for f in res.flights[: v.flights]]


@dataclass(frozen=True)
class ChainRun:
    """One ``process`` call: the dataframes after it and what its stages cost."""

    frames: dict[str, Frame]
    n_frames: int
    align_s: float
    detect_s: float
    engine_s: float
    wall_s: float

    def per_frame(self) -> dict[str, float]:
        """Seconds per frame of each stage and of the whole chain."""
        n = max(self.n_frames, 1)
        return {
            "align_s_per_frame": self.align_s / n,
            "detect_s_per_frame": self.detect_s / n,
            "engine_s_per_frame": self.engine_s / n,
            "chain_s_per_frame": self.wall_s / n,
        }


def register_demo_models(store: Path, models: Mapping[str, Path]) -> None:
    """Register the demo's models (by class) under the programs' model names."""
    with Catalog.open(store) as cat:
        for name, cls in MODEL_CLASSES.items():
            register_model(cat, name, models[cls], cls)


def run_chain(
    dirs: Sequence[Path],
    cfg: ChainConfig,
    store: Path,
    out: Path,
    project: Project | None,
    run_params: RunParams,
    n_frames: int,
    min_scores: Mapping[str, float] | None = None,
) -> ChainRun:
    """``skyquery process`` of ``dirs`` with ``cfg``'s aligner into ``store``, timed
    (without ``project``: ingest, alignment and detection only).

    Flights already processed in ``store`` are skipped; the times are this call's, and
    ``n_frames`` the frames it processed (for the per-frame figures). ``min_scores``:
    the detectors' operating points, by model name (``ProcessParams.min_scores``).

    Raises
    ------
    RuntimeError
        A flight stopped with an error (the bench's flights are all valid).
    """
    ex = TimedInProcess()
    tick = StageClock()
    t0 = time.perf_counter()
    rep = process_flights(
        list(dirs), store,
        params=ProcessParams(method=cfg.method, scale=cfg.scale, min_scores=min_scores or {}),
        project=project, out=out if project is not None else None, run_params=run_params,
        executor=ex, progress=tick,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    if rep.failed:
        raise RuntimeError(f"{cfg.label}: {rep.failed[0].error}")
    engine = tick.span_s("engine")
    return ChainRun(rep.outputs, n_frames, ex.seconds["align_job"], ex.seconds["detect_job"],
                    engine, wall)  # fmt: skip


def keep_scores_above(src: Path, dst: Path, min_scores: Mapping[str, float]) -> None:
    """Copy store ``src`` to ``dst`` without the detections scoring below each model's
    minimum, and without the engine's state (the programs then run afresh on the copy).

    The detections kept are what detecting with ``ProcessParams.min_scores`` stores: a
    peak is kept when it scores at least the minimum, and peak finding does not depend on
    the minimum otherwise.
    """
    import shutil

    import duckdb

    shutil.copyfile(src, dst)
    con = duckdb.connect(str(dst))
    try:
        for model, lo in min_scores.items():
            con.execute("DELETE FROM detections WHERE model = ? AND score < ?", [model, lo])
        con.execute("DROP TABLE IF EXISTS engine_state")
        con.execute("CHECKPOINT")
    finally:
        con.close()
