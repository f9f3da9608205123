"""bench/data/route: the scheduler's captured take-off problems match their manifest."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from skyquery.experiments.scheduling.sim import MPH40_MPS, ScheduleParams
from skyquery.routing import RoutingProblem

DATA = Path(__file__).resolve().parents[2] / "bench" / "data" / "route"
MANIFEST = json.loads((DATA / "manifest.json").read_text())


@pytest.mark.parametrize("name", sorted(MANIFEST["sha256"]))
def test_captured_problem_matches_its_checksum_and_the_scheduler(name: str) -> None:
    """Each file has its manifest checksum and the scheduler's shape: one drone at the
    depot with the one-hour battery at 40 mph, 512 m grid cells with the 43 s sweep."""
    path = DATA / name
    assert hashlib.sha256(path.read_bytes()).hexdigest() == MANIFEST["sha256"][name]
    p = RoutingProblem.from_json(path)
    (drone,) = p.drones
    assert (drone.x_m, drone.y_m) == p.depot_xy_m
    assert drone.battery_s == 3600.0 and drone.speed_mps == pytest.approx(MPH40_MPS)
    assert np.allclose(p.cells.dwell_s, ScheduleParams().dwell_s(512.0))
    # Cell centres sit on the 512 m grid (offset by half a cell from the depot's corner).
    assert np.allclose(np.mod(p.cells.x_m - 256.0, 512.0), 0.0)
    assert np.allclose(np.mod(p.cells.y_m - 256.0, 512.0), 0.0)
    assert 100 <= len(p.cells) <= MANIFEST["run"]["max_candidates"]
    assert (p.cells.prize > 0).all()
