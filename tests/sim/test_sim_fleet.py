"""Tests for fleet scenarios: the sortie schedule, one directory per flight, shared truth."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.flight.io import read_flight_dir
from skyquery.sim.drone import Route
from skyquery.sim.fleet import FixedRoutes, FleetParams, RandomVisits, plan_sorties, run_fleet
from skyquery.sim.world import World, WorldParams

# Depot -> 40 m east -> depot: two triangular legs of 2 sqrt(20) s each plus a 3 s U-turn.
SORTIE_S = 4 * math.sqrt(20.0) + 3.0


@pytest.fixture(scope="module")
def world() -> World:
    """The procedural city of seed 3."""
    return World(WorldParams(seed=3))


def _params() -> FleetParams:
    return FleetParams(
        seed=1, n_drones=2, hours=2 / 60, recharge_minutes=0.5, stagger_minutes=0.25, fps=10.0
    )


def test_schedule_follows_the_sortie_recharge_cycle(world: World) -> None:
    """Two drones over 120 s: take-offs at 0, 15, 30 + T and 45 + T (T = 20.9 s)."""
    px, py = world.pad_center_m
    route = Route(np.array([[px, py], [px + 40.0, py]]))
    sched = plan_sorties(world, FixedRoutes((route,)), _params())
    t0 = _params().start_t
    starts = [round(s[2] - t0, 6) for s in sched]
    assert starts == [0.0, 15.0, round(SORTIE_S + 30.0, 6), round(SORTIE_S + 45.0, 6)]
    assert [s[0] for s in sched] == [0, 1, 0, 1]
    assert all(s[3] == pytest.approx(SORTIE_S, abs=1e-6) for s in sched)


def test_fleet_writes_one_directory_per_flight_and_the_world_truth_once(
    world: World, tmp_path: Path
) -> None:
    """4 flight directories from the depot, world/ once, no per-flight world truth."""
    px, py = world.pad_center_m
    route = Route(np.array([[px, py], [px + 40.0, py]]))
    res = run_fleet(world, [route], _params(), tmp_path)
    summary = json.loads((tmp_path / "scenario.json").read_text())
    pre = summary["id_prefix"]
    assert [f.flight_id for f in res.flights] == [f"{pre}-d1-s001", f"{pre}-d2-s001",
                                                  f"{pre}-d1-s002", f"{pre}-d2-s002"]  # fmt: skip
    assert summary["simulator"] == "skyquery"
    assert [f["dir"] for f in summary["flights"]] == [f"flights/{f.flight_id}" for f in res.flights]
    assert (tmp_path / "world/parked_intervals.csv").is_file()
    for f in res.flights:
        fd = read_flight_dir(f.out_dir, require_media=False)
        assert fd.flight.extra["render"] is False
        assert float(fd.telemetry.t[0]) == pytest.approx(f.start_t, abs=1e-6)
        assert not (f.out_dir / "groundtruth/world").exists()
        first = (f.out_dir / "groundtruth/poses.csv").read_text().splitlines()[1].split(",")
        assert (float(first[2]), float(first[3])) == pytest.approx((px, py), abs=1e-4)
    # Parked intervals span the whole window, so they outlast the first flight.
    parked = np.loadtxt(tmp_path / "world/parked_intervals.csv", delimiter=",", skiprows=1)
    assert float(parked[:, 3].max()) > res.flights[-1].start_t


def test_random_visits_are_seeded_per_drone_and_sortie() -> None:
    """The same (seed, drone, sortie) gives the same route; another sortie differs."""
    rv = RandomVisits((-100.0, -100.0, 100.0, 100.0), n_points=3, seed=5)
    a = rv.next_route(1, 2, 0.0, (0.0, 0.0)).waypoints_m
    b = rv.next_route(1, 2, 99.0, (0.0, 0.0)).waypoints_m
    c = rv.next_route(1, 3, 0.0, (0.0, 0.0)).waypoints_m
    np.testing.assert_array_equal(a, b)
    assert a.shape == (5, 2) and not np.array_equal(a, c)
    assert np.all(np.abs(a[1:-1]) <= 100.0) and np.array_equal(a[0], a[-1])


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"n_drones": 0}, "n_drones must be an integer in"),
        ({"hours": 30.0}, "hours must be in"),
        ({"id_prefix": "a/b"}, "expected fleet id_prefix of 1-64 letters"),
        ({"seed": -1}, "fleet seed must be an integer in"),
    ],
)
def test_fleet_params_reject_bad_values(kw: dict[str, object], match: str) -> None:
    """Each invalid fleet parameter raises ParamError naming it."""
    with pytest.raises(ParamError, match=match):
        FleetParams(**kw)  # type: ignore[arg-type]
