"""The hazards and pedestrian programs on hand-placed events (one 10 fps flight)."""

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
from skyquery.engine.ops.import_ import Import, ImportParams
from skyquery.engine.plan import PlanParams, plan_project

ROOT = Path(__file__).resolve().parents[2]
N = 61  # frames at 10 fps over a 30 m square
SIDE = 30.0


def _layer(path: Path, x0: float, y0: float, x1: float, y1: float) -> None:
    """A 0.25 m/px PNG of one white box on the 30 m square, with a world file."""
    px = int(SIDE / 0.25)
    img = np.zeros((px, px), np.uint8)
    c0, c1 = int(x0 / 0.25), int(x1 / 0.25)
    r0, r1 = int((SIDE - y1) / 0.25), int((SIDE - y0) / 0.25)
    img[r0:r1, c0:c1] = 255
    Image.fromarray(img).save(path)
    path.with_suffix(".pgw").write_text("0.25\n0\n0\n-0.25\n0.125\n29.875\n")


def _ctx(
    tmp: Path, tracks: list[tuple[str, np.ndarray, np.ndarray, float, float]]
) -> MemoryContext:
    """One flight; each track is (class, x per frame, y per frame, length, width)."""
    t = np.arange(N) / 10.0
    parts = []
    for cls, x, y, length, width in tracks:
        parts.append((np.arange(N), np.full(N, cls, object), x, y, length, width))
    f = np.concatenate([p[0] for p in parts])
    order = np.argsort(f, kind="stable")
    col = {
        "frame_idx": f,
        "cls_": np.concatenate([p[1] for p in parts]),
        "x_m": np.concatenate([p[2] for p in parts]),
        "y_m": np.concatenate([p[3] for p in parts]),
        "length_m": np.concatenate([np.full(N, p[4]) for p in parts]),
        "width_m": np.concatenate([np.full(N, p[5]) for p in parts]),
    }
    d = Detections.from_columns(
        id=detection_ids("f", len(f)), flight_id="f", t=t[col["frame_idx"][order]],
        heading_rad=np.pi / 2, model="groundtruth", **{k: v[order] for k, v in col.items()},
    )  # fmt: skip
    polys = np.asarray([shapely.box(0, 0, SIDE, SIDE)] * N, dtype=object)
    foot = Footprints(np.full(N, "f", object), np.arange(N), t, polys)
    return MemoryContext.from_tables(d, foot, bounds_m=(0.0, 0.0, SIDE, SIDE), base_dir=tmp)


def _run(tmp: Path, ctx: MemoryContext, names: list[str]) -> dict[str, Sequences]:
    """The named programs (with the car part of parking.sky), 1.5 m default cells."""
    cars = (
        "cars = ObjectDetection(Video, 'groundtruth', cls='car')\ncar_traj = ObjectTracking(cars)\n"
    )
    progs = [] if "parking.sky" in names else [(str(tmp / "cars.sky"), cars)]
    for n in names:
        text = (ROOT / "examples" / "programs" / n).read_text(encoding="utf-8")
        text = text.replace("'ped_model'", "'groundtruth', cls='pedestrian'")
        text = text.replace("'car_model'", "'groundtruth', cls='car'")
        progs.append((str(tmp / n), text))
    plan = plan_project(parse_project(progs), PlanParams(default_cell_m=1.5), check_files=True)
    out = Executor(plan, ctx, persist=False).run_batch(["f"])
    return {k: v.frame for k, v in out.items() if isinstance(v.frame, Sequences)}


def _oid(seqs: Sequences, d: Detections) -> list[float]:
    """The x position of each sequence's first detection (which object it is)."""
    return sorted(np.round(d.x_m[seqs.members[seqs.offsets[:-1]]], 1).tolist())


def test_hazards_finds_a_cycle_lane_stop_not_a_legally_parked_car(tmp_path: Path) -> None:
    """A car stopped in a 1.8 m cycle lane is a hazard; one parked 2.1 m beside it is not."""
    _layer(tmp_path / "cycling-lanes.png", 10.0, 0.0, 11.8, SIDE)
    ctx = _ctx(
        tmp_path,
        [
            ("car", np.full(N, 10.9), np.full(N, 15.0), 4.5, 1.8),  # in the lane
            ("car", np.full(N, 13.0), np.full(N, 5.0), 4.5, 1.8),  # parking lane beside it
        ],
    )
    out = _run(tmp_path, ctx, ["hazards.sky"])
    h = out["hazards"]
    assert len(out["stopped"]) == 2
    assert len(h) == 1
    assert _oid(h, h.detections) == [10.9]


def test_ped_road_finds_a_jaywalk_not_a_crosswalk_crossing(tmp_path: Path) -> None:
    """A walker crossing the road at y = 10 is in ped_road; one on the crosswalk is not."""
    _layer(tmp_path / "crosswalks.png", 0.0, 20.0, SIDE, 23.0)
    f = np.arange(N)
    walk = 2.0 + f * 0.135  # 1.35 m/s at 10 fps, across the road at x = 5
    ctx = _ctx(
        tmp_path,
        [
            ("car", np.full(N, 5.2), f * 0.48, 4.5, 1.8),  # drives north along x = 5.2
            ("pedestrian", walk, np.full(N, 10.0), 0.3, 0.5),  # jaywalk
            ("pedestrian", walk + 0.01, np.full(N, 21.5), 0.3, 0.5),  # on the crosswalk
        ],
    )
    out = _run(tmp_path, ctx, ["parking.sky", "pedestrians.sky"])
    assert len(out["good"]) == 2
    pr = out["ped_road"]
    assert len(pr) == 1
    assert float(np.median(pr.detections.y_m[pr.members])) == 10.0


def test_import_png_keeps_a_lane_narrower_than_half_a_cell(tmp_path: Path) -> None:
    """A 1.8 m lane on 5 m cells is kept where it covers the cell centre (x = 12.5)."""
    _layer(tmp_path / "lane.png", 11.6, 0.0, 13.4, SIDE)
    ctx = _ctx(tmp_path, [("car", np.full(N, 1.0), np.full(N, 1.0), 4.5, 1.8)])
    from skyquery.engine.context import BatchContext

    b = BatchContext(ctx, ("f",), ("f",), 0.0, 0.0)
    m = Import(ImportParams("lane.png", cell=5.0, base_dir=str(tmp_path))).run(b)
    dense = m.to_dense()
    assert dense[:, 2].tolist() == [1.0] * 6
    assert dense.sum() == 6.0
