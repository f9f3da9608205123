"""The demo: the closed loop, headless, over the procedural city; a summary and PNGs.

``make demo`` runs this. Three simulated drones over MAVLink fly the parking program's
priorities for a fixed number of rounds (:mod:`skyquery.pipeline.loop`: the first round
surveys the city; each later one routes the drones where the priorities are; every landed
flight goes into the store and the program's dataframes), on an accelerated clock. Then
the summary (flights, frames, detections, spots F1 against the simulator's truth, the
priorities' top cells, wall time) and three PNGs of the program's matrices on the city map
(the parked-car counts, the spots, the priorities, with the last round's routes). With
``DEMO_HEADLESS=1`` (or until a web UI is asked for) that is all it does.

By default the detections are the simulator's true objects with noise (video off), so
the demo reaches its first results in about two minutes on two cores; ``video=True`` renders
each flight and runs the full chain (the fast alignment and a registered detector), which
on two cores runs at about 2x real time (bench/loop.py).

The output folder. The demo writes a marker file (:data:`MARKER`) into every folder it
writes, and writes only into a folder that is missing, empty, or marked. A rerun into a
marked folder replaces the entries the demo writes (:data:`DEMO_ENTRIES`) and leaves
anything else a user put there alone; a non-empty folder without the marker is refused
before anything is written. If the run fails, what it wrote is removed again (and the
folder too, when this run created it).
"""

from __future__ import annotations

import math
import shutil
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from skyquery.errors import ParamError

#: The file that marks a folder as a demo output, which a later run may replace.
MARKER = ".skyquery-demo"
#: The entries the demo writes into its folder: a rerun replaces these and nothing else.
DEMO_ENTRIES: tuple[str, ...] = (
    "loop",
    "skyquery.duckdb",
    "skyquery.duckdb.wal",
    "skyquery-server",
    "map_raw.png",
    "map_spots.png",
    "map_priorities.png",
)
#: The simulated hours of a demo with no ``rounds``: it runs until stopped.
UNTIL_STOPPED_H = 100 * 365 * 24.0
#: The matrices drawn on the map: (dataframe, PNG, title).
MAPS: tuple[tuple[str, str, str], ...] = (
    ("raw", "map_raw.png", "parked cars per cell (latest observation)"),
    ("spots", "map_spots.png", "parking spots found"),
    ("priorities", "map_priorities.png", "priorities (where the next round flies)"),
)


@dataclass(frozen=True)
class DemoParams:
    """Settings of the demo run; validated on construction.

    ``rounds`` None runs the loop until it is stopped (the served demo).
    ``minutes`` is the longest route a drone flies per round, ``dwell_s`` its hover over
    each cell (the parking program counts a car as parked after 120 s stopped, and with
    video off no crops let Merge join sightings of different passes); ``fps`` and
    ``camera_scale`` set the video when ``video`` is on.
    """

    minutes: float = 8.0
    fps: float = 5.0
    camera_scale: float = 0.5
    world_seed: int = 0
    seed: int = 0
    altitude_m: float = 40.0
    rounds: int | None = 3
    drones: int = 3
    speedup: float = 20.0
    video: bool = False
    dwell_s: float = 125.0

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
        if not (math.isfinite(self.dwell_s) and 0.0 <= self.dwell_s <= 600.0):
            raise ParamError(f"demo dwell_s must be in [0, 600] s, got {self.dwell_s}")
        if self.rounds is not None and not (
            isinstance(self.rounds, int) and 1 <= self.rounds <= 100
        ):
            raise ParamError(f"demo rounds must be an integer in [1, 100], got {self.rounds!r}")

    def loop(self) -> Any:
        """The loop's settings (:class:`~skyquery.pipeline.loop.LoopParams`)."""
        from skyquery.pipeline.loop import LoopParams

        # No rounds: until stopped (the served demo), i.e. a century of simulated time.
        hours = None if self.rounds is not None else UNTIL_STOPPED_H
        return LoopParams(drones=self.drones, rounds=self.rounds, sim_hours=hours,
                          speedup=self.speedup,
                          video=self.video, world_seed=self.world_seed, agents_seed=self.seed,
                          alt_m=self.altitude_m, max_route_s=max(self.minutes * 60.0, 30.0),
                          fps=self.fps, video_scale=self.camera_scale,
                          dwell_s=self.dwell_s)  # fmt: skip


@dataclass(frozen=True)
class DemoSummary:
    """What the demo's loop did, and the PNGs it drew."""

    out_dir: Path
    loop: Any  # skyquery.pipeline.loop.LoopSummary
    maps: dict[str, Path]
    wall_s: float


def run_demo(
    out_dir: str | Path,
    params: DemoParams | None = None,
    on_progress: Callable[[str, int, int], None] | None = None,
) -> DemoSummary:
    """Run the closed loop headless into ``out_dir`` and draw its matrices.

    ``out_dir`` must be missing, empty, or a previous demo output (it holds :data:`MARKER`);
    anything else is refused with a :class:`~skyquery.errors.ParamError` before anything is
    written. A previous output's :data:`DEMO_ENTRIES` are replaced; other files stay.
    """
    p = params or DemoParams()
    out = Path(out_dir)
    check_out_dir(out)
    with claimed(out):
        return _run(out, p, on_progress)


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
def claimed(out: Path) -> Iterator[None]:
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


def _run(
    out: Path, p: DemoParams, on_progress: Callable[[str, int, int], None] | None
) -> DemoSummary:
    from skyquery.pipeline.loop import run_loop

    t0 = time.monotonic()
    loop_dir = out / "loop"
    s = run_loop(out / "skyquery.duckdb", loop_dir, p.loop(), progress=on_progress)
    maps = draw_maps(loop_dir, out, p.world_seed)
    return DemoSummary(out, s, maps, time.monotonic() - t0)


def draw_maps(loop_dir: Path, out: Path, world_seed: int) -> dict[str, Path]:
    """A PNG per matrix of :data:`MAPS` (those the program wrote): the matrix's latest
    value per cell over the city's layers, with the last round's routes."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pyarrow.parquet as pq
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Polygon as MplPolygon

    from skyquery.engine.dataframes.matrix import Matrix
    from skyquery.pipeline.loop import OUTPUTS_DIR, latest_per_cell
    from skyquery.pipeline.preview import LAYER_STYLE
    from skyquery.sim.world import World, WorldParams

    world = World(WorldParams(seed=world_seed))
    routes = []
    rdirs = sorted((loop_dir / "routes").glob("round-*"))
    if rdirs:
        for f in sorted(rdirs[-1].glob("*.json")):
            wps = json.loads(f.read_text())["waypoints"]
            routes.append((f.stem, np.array([[w["x_m"], w["y_m"]] for w in wps])))
    drawn: dict[str, Path] = {}
    for name, png, title in MAPS:
        path = loop_dir / OUTPUTS_DIR / f"{name}.parquet"
        if not path.is_file():
            continue
        m = Matrix.from_arrow(pq.read_table(path))
        grid = m.grid
        ids, values = latest_per_cell(m)
        dense = np.full(grid.n_cells, np.nan)
        dense[ids] = values
        fig, ax = plt.subplots(figsize=(8, 8), dpi=100)
        for layer in ("carriageway", "lots", "buildings"):
            st = LAYER_STYLE[layer]
            geoms = getattr(world.plan, layer)
            polys = list(getattr(geoms, "geoms", [geoms])) if not isinstance(geoms, list) else geoms
            patches = [MplPolygon(np.asarray(q.exterior.coords), closed=True)
                       for q in polys if hasattr(q, "exterior")]  # fmt: skip
            ax.add_collection(PatchCollection(patches, facecolor=str(st["fc"]),
                                              edgecolor=str(st["ec"]), alpha=0.6))  # fmt: skip
        x0, y0, x1, y1 = grid.bounds_m
        img = ax.imshow(dense.reshape(grid.n_rows, grid.n_cols), origin="lower",
                        extent=(x0, x1, y0, y1), cmap="magma", alpha=0.6)  # fmt: skip
        fig.colorbar(img, ax=ax, shrink=0.7, label=name)
        for drone, xy in routes:
            if len(xy):
                ax.plot(xy[:, 0], xy[:, 1], "-o", ms=3, lw=1.2, label=f"{drone}: last route")
        px, py = world.pad_center_m
        ax.plot([px], [py], "s", c="cyan", ms=8, label="pads")
        wx0, wy0, wx1, wy1 = world.bounds_m
        ax.set_xlim(wx0, wx1)
        ax.set_ylim(wy0, wy1)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m, east)")
        ax.set_ylabel("y (m, north)")
        ax.set_title(f"{name}: {title}")
        ax.legend(loc="upper right", fontsize=7)
        fig.tight_layout()
        dest = out / png
        fig.savefig(dest)
        plt.close(fig)
        drawn[name] = dest
    return drawn
