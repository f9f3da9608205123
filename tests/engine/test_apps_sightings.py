"""The hazards and pedestrian programs over several flights: one row per sighting, late roads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import shapely
from PIL import Image

from skyquery.engine import parse_project
from skyquery.engine.context import MemoryContext
from skyquery.engine.dataframes import Detections, Footprints, Sequences
from skyquery.engine.execute import Executor
from skyquery.engine.ops.detection import detection_ids
from skyquery.engine.plan import Plan, PlanParams, plan_project

ROOT = Path(__file__).resolve().parents[2]
SIDE = 30.0
FPS = 10.0
# One track: (flight, class, first frame, x per frame, y per frame, length, width).
Track = tuple[str, str, int, np.ndarray, np.ndarray, float, float]


def _lane_png(path: Path, x0: float, x1: float) -> None:
    """A 0.25 m/px PNG of the strip x0 <= x < x1 over the 30 m square, with a world file."""
    px = int(SIDE / 0.25)
    img = np.zeros((px, px), np.uint8)
    img[:, int(x0 / 0.25) : int(x1 / 0.25)] = 255
    Image.fromarray(img).save(path)
    path.with_suffix(".pgw").write_text("0.25\n0\n0\n-0.25\n0.125\n29.875\n")


def _ctx(tmp: Path, flights: dict[str, tuple[float, int]], tracks: list[Track]) -> MemoryContext:
    """Flights (name: start time, frames) whose frames all see the square, and tracks."""
    foots, dets = [], []
    for name, (t0, n) in flights.items():
        t = t0 + np.arange(n) / FPS
        polys = np.asarray([shapely.box(0, 0, SIDE, SIDE)] * n, dtype=object)
        foots.append(Footprints(np.full(n, name, object), np.arange(n), t, polys))
        rows = [tr for tr in tracks if tr[0] == name]
        f = np.concatenate([tr[2] + np.arange(len(tr[3])) for tr in rows])
        order = np.argsort(f, kind="stable")
        col = {
            "frame_idx": f,
            "cls_": np.concatenate([np.full(len(tr[3]), tr[1], object) for tr in rows]),
            "x_m": np.concatenate([tr[3] for tr in rows]),
            "y_m": np.concatenate([tr[4] for tr in rows]),
            "length_m": np.concatenate([np.full(len(tr[3]), tr[5]) for tr in rows]),
            "width_m": np.concatenate([np.full(len(tr[3]), tr[6]) for tr in rows]),
        }
        dets.append(
            Detections.from_columns(
                id=detection_ids(name, len(f)),
                flight_id=name,
                t=t0 + f[order] / FPS,
                heading_rad=np.pi / 2,
                model="groundtruth",
                **{k: v[order] for k, v in col.items()},
            )
        )
    return MemoryContext.from_tables(
        Detections.concat(dets), Footprints.concat(foots), bounds_m=(0.0, 0.0, SIDE, SIDE),
        base_dir=tmp,
    )  # fmt: skip


def _plan(tmp: Path, names: list[str]) -> Plan:
    """The named example programs on the ground-truth source, 1.5 m default cells."""
    progs = []
    for n in names:
        text = (ROOT / "examples" / "programs" / n).read_text(encoding="utf-8")
        text = text.replace("'ped_model'", "'groundtruth', cls='pedestrian'")
        text = text.replace("'car_model'", "'groundtruth', cls='car'")
        progs.append((str(tmp / n), text))
    return plan_project(parse_project(progs), PlanParams(default_cell_m=1.5), check_files=True)


def _spans(seqs: Sequences) -> list[tuple[str, float, float]]:
    """(flight, start, end) of each sequence, sorted."""
    first = seqs.members[seqs.offsets[:-1]]
    fl = seqs.detections.flight_id[first].tolist()
    return sorted(
        zip(fl, np.round(seqs.start_t, 1).tolist(), np.round(seqs.end_t, 1).tolist(), strict=True)
    )


def test_hazards_reports_a_stop_once_per_pass_and_skips_a_short_one(tmp_path: Path) -> None:
    """A car stopped in the lane over two 7 s passes gives two hazards; a 4 s stop gives none."""
    _lane_png(tmp_path / "cycling-lanes.png", 10.0, 11.8)
    still = np.full(71, 10.9)
    ctx = _ctx(
        tmp_path,
        {"p1": (0.0, 71), "p2": (100.0, 71)},
        [
            ("p1", "car", 0, still, np.full(71, 15.0), 4.5, 1.8),
            ("p2", "car", 0, still, np.full(71, 15.0), 4.5, 1.8),
            # A 4 s stop in the lane on the second pass: 3.7 s once tracked (SORT drops the
            # first two detections of a track born mid-flight).
            ("p2", "car", 20, np.full(40, 10.9), np.full(40, 4.0), 4.5, 1.8),
        ],
    )
    plan = _plan(tmp_path, ["parking.sky", "hazards.sky"])
    out = Executor(plan, ctx, persist=False).run_batch(["p1", "p2"])
    h = out["hazards"].frame
    assert isinstance(h, Sequences)
    assert len(out["car_traj"].frame) == 3
    # Tracks born in a flight's first frames are reported from their first detection (as
    # in the published SORT): frames 0..70 of each pass, 7 s each.
    assert _spans(h) == [("p1", 0.0, 7.0), ("p2", 100.0, 107.0)]


def test_ped_road_reports_a_jaywalk_once_a_later_flight_shows_the_road(tmp_path: Path) -> None:
    """A jaywalk seen before any car drove there joins ped_road once a later flight maps it."""
    _lane_png(tmp_path / "crosswalks.png", 0.0, 0.0)  # no crosswalks
    f = np.arange(61)
    ctx = _ctx(
        tmp_path,
        {"walk": (0.0, 61), "cars": (600.0, 61)},
        [
            ("walk", "pedestrian", 0, 2.0 + f * 0.135, np.full(61, 10.0), 0.3, 0.5),
            ("walk", "pedestrian", 0, 2.0 + f * 0.135, np.full(61, 25.0), 0.3, 0.5),
            ("cars", "car", 0, np.full(61, 5.2), f * 0.48, 4.5, 1.8),  # x = 5.2, y 0 to 29
            # A walker on the pavement beside the road (x = 8.5), never on it.
            ("cars", "pedestrian", 0, np.full(61, 8.5), 2.0 + f * 0.135, 0.3, 0.5),
        ],
    )
    plan = _plan(tmp_path, ["parking.sky", "pedestrians.sky"])
    ex = Executor(plan, ctx, persist=False)
    first = ex.run_batch(["walk"])
    assert len(first["good"].frame) == 2
    assert len(first["ped_road"].frame) == 0  # no car seen yet: no road known
    second = ex.run_batch(["cars"])
    pr = second["ped_road"].frame
    assert isinstance(pr, Sequences)
    assert len(second["good"].frame) == 3
    # The first walker's crossing (y = 10) and the second's (y = 25): the car's line spans
    # y = 0..29 so both cross it; the pavement walker does not.
    assert _spans(pr) == [("walk", 0.0, 6.0), ("walk", 0.0, 6.0)]
    assert sorted(np.unique(pr.detections.y_m[pr.members]).tolist()) == [10.0, 25.0]
    once = Executor(plan, ctx, persist=False).run_batch(["walk", "cars"])
    assert once["ped_road"].frame.id.tolist() == pr.id.tolist()
