"""A scenario: one drone flies a route over a world and writes a complete flight directory.

Output (``out_dir``)::

    flight.json              skyquery.flight.model.Flight.to_dict(); extra["render"] says
                             whether video.mp4 was written, extra["simulator"] the seeds,
                             extra["files"] every other file of the directory
    video.mp4                H.264 (libx264, yuv420p); absent in fast mode
    telemetry.csv            t,lon,lat,alt_m,yaw_deg,speed_mps,battery_pct (noisy, 10 Hz),
                             written by skyquery.flight.telemetry.csv.write_csv
    groundtruth/             poses.csv, footprints.csv, objects.csv and world/ (the true poses,
                             footprints, objects in view and world events; written by
                             skyquery.flight.groundtruth, which lists the columns; a fleet
                             scenario writes world/ once, beside its flights)
    layers/                  roads, crosswalks, cycling-lanes, parking-stalls: 0/255 PNG
                             masks with .pgw world files (skyquery.sim.layers)

The directory is built under a temporary name beside ``out_dir`` and renamed into place when
complete (:func:`skyquery.flight.io.staged_dir`): an error or Ctrl-C leaves no flight
directory and no temporary folder. ``out_dir`` must be new or empty, or, with
``overwrite=True``, a directory the simulator wrote (:mod:`skyquery.sim.outdir`).

A rendered directory reads with :func:`skyquery.flight.io.read_flight_dir` and ingests with
:func:`skyquery.store.ingest.ingest_flight_dir`. A fast-mode directory has no video, so it
reads with ``read_flight_dir(path, require_media=False)``; ingest (which probes the video)
refuses it.

Telemetry and ground truth are written with fixed number formats from seeded draws, so the
same seed gives the same bytes. The video is not compared byte for byte (x264 threads).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skyquery.arrays import FloatArray
from skyquery.errors import ParamError
from skyquery.flight.groundtruth import (
    WORLD_DIR,
    Jaywalks,
    Lots,
    Spots,
    TrueFootprints,
    TrueObjects,
    TruePoses,
    WorldTruth,
    write_footprints,
    write_objects,
    write_poses,
)
from skyquery.flight.groundtruth import write_world_truth as write_world_files
from skyquery.flight.io import (
    FILES_KEY,
    FLIGHT_JSON,
    GROUNDTRUTH_DIR,
    LAYERS_DIR,
    TELEMETRY_CSV,
    staged_dir,
    write_flight_json,
)
from skyquery.flight.model import Flight, Telemetry
from skyquery.flight.telemetry.csv import write_csv
from skyquery.geo.camera import Camera, Pose
from skyquery.sim.agents import Agents, AgentsParams
from skyquery.sim.drone import DroneParams, Route, Trajectory, simulate_telemetry
from skyquery.sim.ids import check_flight_id, derived_id
from skyquery.sim.layers import link_layers, write_layers
from skyquery.sim.objects import CLASSES
from skyquery.sim.outdir import check_out_dir
from skyquery.sim.render import Renderer, RenderParams, VideoWriter, object_boxes_px, paper_camera
from skyquery.sim.world import World

#: 2024-05-14 14:00 UTC (09:00 in Ohio): a weekday morning, lots filling up.
DEFAULT_START_T = 1715695200.0


@dataclass(frozen=True)
class ScenarioParams:
    """One flight's settings.

    Parameters
    ----------
    seed : int
        Seeds the sensors, agents and camera effects (the world has its own seed).
    minutes : float
        Flight duration.
    start_t : float
        Unix time of frame 0.
    fps : float
        Video frame rate (30, as consumer drones record 1080p).
    render : bool
        False is the fast mode: no video, but poses, footprints and all ground truth.
    camera_scale : float
        Scales the paper's 1920 x 1080 camera (e.g. 1/6 for quick tests).
    flight_id : str or None
        Written to flight.json. None (the default) derives a unique one from the inputs
        and the output folder (:func:`skyquery.sim.ids.derived_id`).
    drone_name : str
        Written to flight.json.
    drone, agents, render_params : params
        The drone, its agents and its camera's sensor effects.
    """

    seed: int = 0
    minutes: float = 2.0
    start_t: float = DEFAULT_START_T
    fps: float = 30.0
    render: bool = True
    camera_scale: float = 1.0
    flight_id: str | None = None
    drone_name: str = "sim-drone-1"
    drone: DroneParams = field(default_factory=DroneParams)
    agents: AgentsParams | None = None
    render_params: RenderParams | None = None
    crf: int = 23

    def __post_init__(self) -> None:
        if not (0.0 < self.minutes <= 24 * 60):
            raise ParamError(f"scenario minutes must be in (0, 1440], got {self.minutes!r}")
        if not (1.0 <= self.fps <= 120.0):
            raise ParamError(f"scenario fps must be in [1, 120], got {self.fps!r}")
        if not (0.05 <= self.camera_scale <= 2.0):
            raise ParamError(f"camera_scale must be in [0.05, 2], got {self.camera_scale!r}")
        if not math.isfinite(self.start_t):
            raise ParamError(f"scenario start_t must be finite, got {self.start_t!r}")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**63):
            raise ParamError(f"scenario seed must be an integer in [0, 2**63), got {self.seed!r}")
        if self.flight_id is not None:
            check_flight_id(self.flight_id)


@dataclass(frozen=True)
class FlightResult:
    """What a scenario run wrote."""

    out_dir: Path
    n_frames: int
    n_object_rows: int
    telemetry: Telemetry
    flight_id: str


def run_flight(
    world: World,
    route: Route,
    params: ScenarioParams,
    out_dir: str | Path,
    on_frame: Callable[[int, int], None] | None = None,
    *,
    agents: Agents | None = None,
    world_truth: bool = True,
    overwrite: bool = False,
    layers_src: Path | None = None,
) -> FlightResult:
    """Fly ``route`` over ``world`` and write the flight directory ``out_dir``.

    Parameters
    ----------
    world : World
        The world.
    route : Route
        Waypoints in the world's local metres.
    params : ScenarioParams
        Duration, seeds, fast mode, camera.
    out_dir : path
        Created (with parents) when complete. It must not exist or be empty, unless
        ``overwrite`` is true and it is a directory the simulator wrote, which is then
        replaced whole (once the new one is complete).
    on_frame : callable, optional
        Called as ``on_frame(done, total)`` after each frame (for progress bars).
    agents : Agents, optional
        The world's agents, shared by several flights (a fleet); they must cover the
        flight's time window. By default the flight draws its own from ``params``.
    world_truth : bool
        Write ``groundtruth/world/`` (a fleet writes it once for all its flights instead).
    overwrite : bool
        Replace an existing simulator output at ``out_dir``.
    layers_src : Path, optional
        A folder of layer files (written by :func:`skyquery.sim.layers.write_layers`) to
        hard-link into ``layers/`` instead of drawing them again (a fleet's sorties).

    Returns
    -------
    FlightResult

    Raises
    ------
    ParamError
        ``out_dir`` may not be written (see :func:`skyquery.sim.outdir.check_out_dir`), or
        ``agents`` do not cover the flight; raised before anything is written.
    """
    out = Path(out_dir)
    check_out_dir(out, overwrite)
    duration_s = params.minutes * 60.0
    flight_id = params.flight_id or derived_id(
        "sim", world.params, world.ortho is not None, route, params, out.absolute()
    )
    if agents is not None and not (
        agents.start_t <= params.start_t and params.start_t + duration_s <= agents.end_t
    ):
        raise ParamError(
            f"the agents cover {agents.start_t:.3f} to {agents.end_t:.3f} s, but flight "
            f"{flight_id} runs {params.start_t:.3f} to {params.start_t + duration_s:.3f} s"
        )
    with staged_dir(out) as tmp:
        n_frames, n_rows, tel = _write_flight(
            world, route, params, flight_id, tmp, str(out), on_frame, agents, world_truth
        )
        if layers_src is None:
            write_layers(world, tmp / LAYERS_DIR)
        else:
            link_layers(layers_src, tmp / LAYERS_DIR, sorted(p.name for p in layers_src.iterdir()))
        _write_flight_json(world, params, flight_id, tmp)
    return FlightResult(out, n_frames, n_rows, tel, flight_id)


def _write_flight_json(world: World, params: ScenarioParams, flight_id: str, d: Path) -> None:
    """flight.json, last: it lists every other file, which the reader then requires."""
    files = sorted(p.relative_to(d).as_posix() for p in d.rglob("*") if p.is_file())
    flight = Flight(
        id=flight_id,
        drone=params.drone_name,
        region=world.region,
        camera=paper_camera(params.camera_scale),
        start_t=params.start_t,
        fps=params.fps,
        extra={
            "simulator": {"world_seed": world.params.seed, "seed": params.seed},
            "render": params.render,
            FILES_KEY: files,
        },
    )
    write_flight_json(flight, d / FLIGHT_JSON)


def _write_flight(
    world: World,
    route: Route,
    params: ScenarioParams,
    flight_id: str,
    out: Path,
    source: str,
    on_frame: Callable[[int, int], None] | None,
    agents: Agents | None,
    world_truth: bool,
) -> tuple[int, int, Telemetry]:
    """Telemetry, ground truth and video into the (empty, temporary) folder ``out``."""
    gt = out / GROUNDTRUTH_DIR
    gt.mkdir()
    duration_s = params.minutes * 60.0
    traj = Trajectory(route, params.drone)
    tel, _ = simulate_telemetry(
        traj, world.region, duration_s, params.start_t, params.seed, source=source
    )
    intr = paper_camera(params.camera_scale)
    write_csv(tel, out / TELEMETRY_CSV)

    n_frames = math.floor(duration_s * params.fps + 1e-9)
    t_rel = np.arange(n_frames, dtype=np.float64) / params.fps
    truth = traj.sample(t_rel)
    t_abs = params.start_t + t_rel
    zeros = np.zeros(n_frames)
    write_poses(
        gt,
        TruePoses(
            np.arange(n_frames), t_abs, truth.x_m, truth.y_m, truth.h_m, truth.yaw_rad, zeros, zeros
        ),
    )
    if agents is None:
        agents = Agents(
            world.plan,
            params.agents or AgentsParams(seed=params.seed),
            params.start_t,
            duration_s + 1.0,
        )
    if world_truth:
        write_world_truth(world, agents, gt / WORLD_DIR)

    renderer = (
        Renderer(world, intr, params.render_params or RenderParams(seed=params.seed))
        if params.render
        else None
    )
    writer = (
        VideoWriter(out / "video.mp4", intr.width_px, intr.height_px, params.fps, crf=params.crf)
        if renderer is not None
        else None
    )
    corners = np.empty((n_frames, 8))
    rows: list[FloatArray] = []
    W, H = float(intr.width_px), float(intr.height_px)
    border = np.array([[0.0, 0.0], [W, 0.0], [W, H], [0.0, H]])
    try:
        for k in range(n_frames):
            pose = Pose(
                float(truth.x_m[k]),
                float(truth.y_m[k]),
                float(truth.h_m[k]),
                float(truth.yaw_rad[k]),
            )
            cam = Camera(intr, pose)
            fp = cam.pixel_to_ground(border)
            corners[k] = fp.ravel()
            objs = agents.states(float(t_abs[k]))
            # Cull by the footprint's bounding box (plus a car length) before projecting.
            m = (
                (objs.x_m > fp[:, 0].min() - 5)
                & (objs.x_m < fp[:, 0].max() + 5)
                & (objs.y_m > fp[:, 1].min() - 5)
                & (objs.y_m < fp[:, 1].max() + 5)
            )
            objs = objs.select(m)
            boxes = object_boxes_px(cam, objs)
            seen = (boxes[:, 2] > 0) & (boxes[:, 0] < W) & (boxes[:, 3] > 0) & (boxes[:, 1] < H)
            if seen.any():
                o = objs.select(seen)
                b = boxes[seen]
                b = np.column_stack(
                    [
                        np.clip(b[:, 0], 0, W),
                        np.clip(b[:, 1], 0, H),
                        np.clip(b[:, 2], 0, W),
                        np.clip(b[:, 3], 0, H),
                    ]
                )
                rows.append(
                    np.column_stack(
                        [
                            np.full(len(o), k),
                            o.object_id,
                            o.cls,
                            o.x_m,
                            o.y_m,
                            o.heading_rad,
                            o.length_m,
                            o.width_m,
                            b,
                        ]
                    )
                )
            if renderer is not None and writer is not None:
                writer.write(renderer.render(pose, objs, float(t_rel[k]), k))
            if on_frame is not None:
                on_frame(k + 1, n_frames)
    except BaseException:
        # Ctrl-C or an error: the folder is removed, so the queued frames and the
        # encoder's flush are dropped rather than waited for.
        if writer is not None:
            writer.abort()
        raise
    if writer is not None:
        writer.close()
    write_footprints(gt, TrueFootprints(np.arange(n_frames), corners.reshape(-1, 4, 2)))
    obj = np.vstack(rows) if rows else np.zeros((0, 12))
    write_objects(
        gt,
        TrueObjects(
            frame_idx=obj[:, 0].astype(np.int64),
            object_id=obj[:, 1].astype(np.int64),
            cls=np.asarray(CLASSES, dtype=object)[obj[:, 2].astype(np.int64)],
            x_m=obj[:, 3],
            y_m=obj[:, 4],
            heading_rad=obj[:, 5],
            length_m=obj[:, 6],
            width_m=obj[:, 7],
            box_px=obj[:, 8:12],
        ),
    )
    return n_frames, len(obj), tel


def write_world_truth(world: World, agents: Agents, d: str | Path) -> None:
    """Write the world's ground truth (spots, lots and every event) into folder ``d``.

    The tables and their files are those of :func:`skyquery.flight.groundtruth.write_world_truth`
    (columns in docs/simulator.md).
    """
    pl = world.plan
    n_spots, n_lots = len(pl.spots), len(pl.lots)
    sales = [agents.sales.get(i) for i in range(n_lots)]
    cr = agents.crossings
    j = cr.jaywalk
    truth = WorldTruth(
        spots=Spots(
            spot_id=np.arange(n_spots),
            lot_id=np.asarray(pl.spot_lot, dtype=np.int64),
            road_id=np.asarray(pl.spot_road, dtype=np.int64),
            kind=np.asarray(
                [pl.lot_kind[lot] if lot >= 0 else "kerb" for lot in pl.spot_lot], dtype=object
            ),
            heading_rad=np.asarray(pl.spot_heading_rad, dtype=np.float64),
            wkt=np.asarray([g.wkt for g in pl.spots], dtype=object),
        ),
        lots=Lots(
            lot_id=np.arange(n_lots),
            kind=np.asarray(pl.lot_kind, dtype=object),
            sale_start_t=np.asarray([np.nan if s is None else s for s in sales], dtype=np.float64),
            wkt=np.asarray([g.wkt for g in pl.lots], dtype=object),
        ),
        parked=agents.parked,
        jaywalks=Jaywalks(
            cr.object_id[j],
            cr.road_id[j],
            cr.x0_m[j],
            cr.y0_m[j],
            cr.x1_m[j],
            cr.y1_m[j],
            cr.t_start[j],
            cr.t_end[j],
        ),
        cycle_stops=agents.cycle_stops,
    )
    write_world_files(d, truth)
