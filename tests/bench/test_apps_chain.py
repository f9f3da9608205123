"""bench/_apps_chain.py: the district route, the timed executor, the configuration labels
and the operating-point copy of a store, on hand-made cases."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import duckdb
import numpy as np
import pytest

from skyquery.sim.world import World, WorldParams

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import _apps_chain as chain


def test_labels_name_the_method_and_scale_but_not_for_direct() -> None:
    assert chain.ChainConfig("fast", 0.25).label == "fast@0.25"
    assert chain.ChainConfig("ortho-sift", 0.5).label == "ortho-sift@0.5"
    assert chain.ChainConfig("direct", 0.25).label == "direct"


def _sleep(s: float) -> float:
    time.sleep(s)
    return s


def _fail() -> None:
    raise ValueError("bad")


def test_timed_executor_sums_seconds_per_job_and_hands_errors_back() -> None:
    """Two jobs of one function (0.05 s and 0.1 s): its total is at least 0.15 s; a job
    that raises is timed too and its error comes out of ``result()``, as a pool's would."""
    ex = chain.TimedInProcess()
    assert ex.submit(_sleep, 0.05).result() == 0.05
    assert ex.submit(_sleep, 0.1).result() == 0.1
    fut = ex.submit(_fail)
    with pytest.raises(ValueError, match="bad"):
        fut.result()
    assert ex.seconds["_sleep"] >= 0.15
    assert set(ex.seconds) == {"_sleep", "_fail"}


def test_district_route_circles_the_pads_block_on_the_road_centre_lines() -> None:
    """World seed 0: pad at (55.5, 25.1); the nearest north-south roads either side are
    at x = -5.8 and 119.2, the east-west ones at y = -37.1 and 83.8 (the plan's roads)."""
    world = World(WorldParams(seed=0))
    px, py = world.pad_center_m
    ns = sorted(r.center_m for r in world.plan.roads if r.axis == "ns")
    ew = sorted(r.center_m for r in world.plan.roads if r.axis == "ew")
    x0, x1 = max(x for x in ns if x < px), min(x for x in ns if x > px)
    y0, y1 = max(y for y in ew if y < py), min(y for y in ew if y > py)
    assert (round(x0, 1), round(x1, 1), round(y0, 1), round(y1, 1)) == (-5.8, 119.2, -37.1, 83.8)
    wp = chain.district_route(world, loops=2).waypoints_m
    corners = np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
    assert wp.shape == (9, 2)
    np.testing.assert_allclose(wp[:8], np.vstack([corners, corners]))
    np.testing.assert_allclose(wp[8], corners[0])


def test_keep_scores_above_drops_only_each_models_low_scores(tmp_path: Path) -> None:
    """car_model rows scoring 0.2, 0.5, 0.9 and ped_model rows 0.1, 0.3: with minimums
    car 0.5 and ped 0.3, the copy keeps 0.5 and 0.9 and 0.3 (at least the minimum); the
    source store is left as it was."""
    src, dst = tmp_path / "a.duckdb", tmp_path / "b.duckdb"
    con = duckdb.connect(str(src))
    con.execute("CREATE TABLE detections (id INTEGER, model VARCHAR, score DOUBLE)")
    con.execute("INSERT INTO detections VALUES (1, 'car_model', 0.2), (2, 'car_model', 0.5), "
                "(3, 'car_model', 0.9), (4, 'ped_model', 0.1), (5, 'ped_model', 0.3)")  # fmt: skip
    con.close()
    chain.keep_scores_above(src, dst, {"car_model": 0.5, "ped_model": 0.3})
    with duckdb.connect(str(dst), read_only=True) as c:
        kept = c.execute("SELECT id FROM detections ORDER BY id").fetchall()
    assert [r[0] for r in kept] == [2, 3, 5]
    with duckdb.connect(str(src), read_only=True) as c:
        assert c.execute("SELECT count(*) FROM detections").fetchall() == [(5,)]
