"""The demo: simulate a flight over the procedural city, ingest it, summarise it, draw it.

This is the first stage of the closed loop that ``make demo`` will grow into (sensing, then
analytics, then routing). Today it runs the sensing half: the simulator flies one drone over a
lawn-mower route and writes a flight directory; the store ingests it; every frame is aligned
with the paper's fast method and with DirectGeoRef, and the fast frames go into the store;
the summary compares the drone's noisy GPS and both alignments with the simulator's true
poses; two PNGs show the flight on the city map and one frame with its ground-truth objects
boxed.

The defaults are 960 x 540 at 10 fps; ``scale=1.0, fps=30`` gives the paper's 1080p30 video.
Their run time is in docs/demo.md.

The output folder. The demo writes a marker file (:data:`MARKER`) into every folder it
writes, and writes only into a folder that is missing, empty, or marked. A rerun into a
marked folder replaces the entries the demo writes (:data:`DEMO_ENTRIES`) and leaves
anything else a user put there alone; a non-empty folder without the marker is refused
before anything is written. If the run fails, what it wrote is removed again (and the
folder too, when this run created it).
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from shapely.geometry import Polygon

from skyquery.align import (
    AlignParams,
    DirectGeoRef,
    FastAligner,
    FramesTable,
    fixes_for_frames,
)
from skyquery.align.metrics import frame_errors_m
from skyquery.align.types import FramePose
from skyquery.arrays import FloatArray
from skyquery.errors import ParamError
from skyquery.flight.groundtruth import (
    WORLD_DIR,
    TruePoses,
    groundtruth_dir,
    read_footprints,
    read_objects,
    read_poses,
    read_world_truth,
)
from skyquery.flight.io import FlightDir, read_flight_dir
from skyquery.flight.video import VideoSource, open_frames
from skyquery.geo.camera import Pose
from skyquery.pipeline.preview import frame_boxes_png, world_map_png
from skyquery.sim.drone import DroneParams, Route
from skyquery.sim.scenario import ScenarioParams, run_flight
from skyquery.sim.world import World, WorldParams
from skyquery.store.catalog import Catalog
from skyquery.store.ingest import ingest_flight_dir
from skyquery.store.queries import count_rows

#: The file that marks a folder as a demo output, which a later run may replace.
MARKER = ".skyquery-demo"
#: The entries the demo writes into its folder: a rerun replaces these and nothing else.
DEMO_ENTRIES: tuple[str, ...] = (
    "flight",
    "skyquery.duckdb",
    "skyquery.duckdb.wal",
    "world_map.png",
    "frame_groundtruth.png",
)


@dataclass(frozen=True)
class DemoParams:
    """Settings of the demo run; validated on construction."""

    minutes: float = 2.0
    fps: float = 10.0
    camera_scale: float = 0.5
    world_seed: int = 7
    seed: int = 0
    altitude_m: float = 60.0

    def __post_init__(self) -> None:
        if not 0 < self.minutes <= 60:
            raise ParamError(f"demo minutes must be in (0, 60], got {self.minutes}")
        if not 1 <= self.fps <= 60:
            raise ParamError(f"demo fps must be in [1, 60], got {self.fps}")
        if not 0.05 <= self.camera_scale <= 1.0:
            raise ParamError(f"demo camera_scale must be in [0.05, 1], got {self.camera_scale}")
        if not 0 < self.altitude_m <= 500:
            raise ParamError(f"demo altitude_m must be in (0, 500], got {self.altitude_m}")
        for name in ("seed", "world_seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 2**32:
                raise ParamError(f"demo {name} must be an integer in [0, 2**32), got {v!r}")


@dataclass(frozen=True)
class DemoSummary:
    """What the demo measured and wrote."""

    out_dir: Path
    flight_id: str
    n_frames: int
    n_telemetry: int
    objects_per_class: dict[str, int]
    n_parked_intervals: int
    n_jaywalks: int
    gps_error_median_m: float
    gps_error_p90_m: float
    align_fast_median_m: float
    align_fast_p90_m: float
    align_direct_median_m: float
    n_frames_ok: int
    store_rows: dict[str, int]
    map_png: Path
    frame_png: Path
    frame_idx: int


def run_demo(
    out_dir: str | Path,
    params: DemoParams | None = None,
    on_frame: Callable[[int, int], None] | None = None,
) -> DemoSummary:
    """Simulate, ingest, summarise and draw into ``out_dir``.

    ``out_dir`` must be missing, empty, or a previous demo output (it holds :data:`MARKER`);
    anything else is refused with a :class:`~skyquery.errors.ParamError` before anything is
    written. A previous output's :data:`DEMO_ENTRIES` are replaced; other files stay.
    """
    p = params or DemoParams()
    out = Path(out_dir)
    check_out_dir(out)
    with _claimed(out):
        return _run(out, p, on_frame)


def check_out_dir(out: Path) -> None:
    """Refuse an ``--out`` the demo may not write: a file, or a user's non-empty folder.

    Raises
    ------
    ParamError
        When ``out`` (or a parent) is a file, or ``out`` is a non-empty folder without
        :data:`MARKER`.
    """
    for parent in out.absolute().parents:
        if parent.exists() and not parent.is_dir():
            raise ParamError(f"expected a folder for --out, got {out} inside the file {parent}")
    if out.exists() and not out.is_dir():
        raise ParamError(f"expected a folder for --out, got the file {out}")
    if out.is_dir() and not (out / MARKER).is_file():
        n = sum(1 for _ in out.iterdir())
        if n:
            raise ParamError(
                f"expected an empty folder or a previous demo output at {out}, got a folder "
                f"with {n} {'entry' if n == 1 else 'entries'}; choose another --out"
            )


def _remove_entries(out: Path) -> None:
    """Delete the demo's own entries in ``out`` (never anything else)."""
    for name in DEMO_ENTRIES:
        path = out / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists() or path.is_symlink():
            path.unlink()


@contextmanager
def _claimed(out: Path) -> Iterator[None]:
    """Mark ``out`` as the demo's, clear its old entries; undo this run's writes on failure."""
    # The outermost folder this run creates (None: ``out`` exists), removed on failure.
    created = next((d for d in reversed([out, *out.parents]) if not d.exists()), None)
    had_marker = (out / MARKER).is_file()
    out.mkdir(parents=True, exist_ok=True)
    # A fresh run must not collide with an older flight whose video bytes differ (x264 is
    # not byte-deterministic across thread counts), so the old store and flight go.
    _remove_entries(out)
    (out / MARKER).write_text("written by skyquery demo; a rerun replaces its entries\n")
    try:
        yield
    except BaseException:
        _remove_entries(out)
        if not had_marker:
            (out / MARKER).unlink(missing_ok=True)
        if created is not None:
            for d in [out, *out.parents]:
                if any(d.iterdir()):
                    break
                d.rmdir()
                if d == created:
                    break
        raise


def _run(out: Path, p: DemoParams, on_frame: Callable[[int, int], None] | None) -> DemoSummary:
    world = World(WorldParams(seed=p.world_seed))
    route = Route.lawnmower((-140.0, -100.0, 140.0, 100.0), spacing_m=40.0)
    scen = ScenarioParams(
        seed=p.seed,
        minutes=p.minutes,
        fps=p.fps,
        camera_scale=p.camera_scale,
        flight_id="demo-0001",
        drone=DroneParams(alt_m=p.altitude_m),
    )
    flight_dir = out / "flight"
    run_flight(world, route, scen, flight_dir, on_frame=on_frame)

    fd = read_flight_dir(flight_dir)
    gt = groundtruth_dir(flight_dir)
    poses = read_poses(gt)
    with Catalog.open(out / "skyquery.duckdb") as cat:
        res = ingest_flight_dir(cat, flight_dir)
        fast_m, direct_m, n_ok = _align(cat, flight_dir, fd, poses)
        store_rows = {
            name: count_rows(cat, name) for name in ("regions", "flights", "telemetry", "frames")
        }

    t_true, x_true, y_true = poses.t, poses.x_m, poses.y_m
    tel = fd.telemetry
    gx, gy = fd.flight.region.to_local(tel.lon, tel.lat)
    inside = (tel.t >= t_true[0]) & (tel.t <= t_true[-1])
    ex = gx[inside] - np.interp(tel.t[inside], t_true, x_true)
    ey = gy[inside] - np.interp(tel.t[inside], t_true, y_true)
    err = np.hypot(ex, ey)

    objects = read_objects(gt)
    obj_frame = objects.frame_idx
    obj_cls = objects.cls
    per_class = {str(c): int(np.sum(obj_cls == c)) for c in sorted(set(obj_cls.tolist()))}

    footprints = [Polygon(q) for q in read_footprints(gt).corners_m[:: max(1, int(p.fps * 10))]]
    map_png = world_map_png(
        world.plan,
        out / "world_map.png",
        true_xy_m=np.column_stack([x_true, y_true]),
        gps_xy_m=np.column_stack([gx, gy]),
        footprints_m=footprints,
        title=f"{fd.flight.id}: true track, GPS track and a footprint every 10 s",
    )

    # The frame with the most objects in view makes the best picture.
    counts = np.bincount(obj_frame, minlength=res.media.frame_count)
    k = int(np.argmax(counts))
    with VideoSource(flight_dir / "video.mp4") as src:
        frame = src.read(k)
    sel = obj_frame == k
    boxes = objects.box_px[sel]
    frame_png = frame_boxes_png(
        frame.image,
        boxes,
        [str(c) for c in obj_cls[sel]],
        out / "frame_groundtruth.png",
        title=f"frame {k} of {fd.flight.id}, ground truth:",
    )

    world_truth = read_world_truth(gt / WORLD_DIR)
    return DemoSummary(
        out_dir=out,
        flight_id=fd.flight.id,
        n_frames=res.media.frame_count,
        n_telemetry=res.telemetry_rows,
        objects_per_class=per_class,
        n_parked_intervals=len(world_truth.parked.object_id),
        n_jaywalks=len(world_truth.jaywalks.object_id),
        gps_error_median_m=float(np.median(err)),
        gps_error_p90_m=float(np.quantile(err, 0.9)),
        align_fast_median_m=float(np.nanmedian(fast_m)),
        align_fast_p90_m=float(np.nanquantile(fast_m, 0.9)),
        align_direct_median_m=float(np.nanmedian(direct_m)),
        n_frames_ok=n_ok,
        store_rows=store_rows,
        map_png=map_png,
        frame_png=frame_png,
        frame_idx=k,
    )


def _align(
    cat: Catalog, flight_dir: Path, fd: FlightDir, poses: TruePoses
) -> tuple[FloatArray, FloatArray, int]:
    """Align every frame (fast and direct); store the fast frames; per-frame errors (m).

    The processing scale brings the frames to 480 pixels wide (1080p at 0.25, the
    paper's setting). Returns the fast and direct per-frame mean ground errors against
    the simulator's true poses, and the number of frames the fast method aligned "ok".
    """
    flight = fd.flight
    intr = flight.camera
    params = AlignParams(scale=min(1.0, 480.0 / intr.width_px))
    fast = FastAligner(intr, params)
    direct = DirectGeoRef(intr, params)
    tel = fd.telemetry.shifted(flight.telemetry_offset_s)
    got: dict[str, list[FramePose]] = {"fast": [], "direct": []}
    with open_frames(flight_dir / "video.mp4", fps=flight.fps or None) as src:
        for fr in src.iter_frames():
            t = flight.start_t + fr.t_s
            fix = fixes_for_frames(tel, flight.region, [t])[0]
            got["fast"].append(fast.push(fr.frame_idx, t, fr.image, fix))
            got["direct"].append(direct.push(fr.frame_idx, t, fr.image, fix))
    fast.close()
    cat.put_frames(flight.id, FramesTable.from_frames(got["fast"], intr))
    by_idx = {int(k): i for i, k in enumerate(poses.frame_idx)}

    def errors(frames: list[FramePose]) -> FloatArray:
        rows = [by_idx[f.frame_idx] for f in frames]
        truth = [
            Pose(poses.x_m[i], poses.y_m[i], poses.h_m[i], poses.yaw_rad[i],
                 poses.pitch_rad[i], poses.roll_rad[i])
            for i in rows
        ]  # fmt: skip
        H = np.stack([f.H_img_to_world for f in frames])
        return frame_errors_m(intr, H, truth)

    n_ok = sum(1 for f in got["fast"] if f.reason == "ok")
    return errors(got["fast"]), errors(got["direct"]), n_ok
