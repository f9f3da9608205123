"""Flight ids: derived per run so flights never collide, or given with --flight-id."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.sim.drone import DroneParams, Route
from skyquery.sim.fleet import FleetParams, run_fleet
from skyquery.sim.ids import check_flight_id, derived_id
from skyquery.sim.scenario import ScenarioParams, run_flight
from skyquery.sim.world import World, WorldParams
from skyquery.store import Catalog
from skyquery.store.ingest import ingest_flight_dir

ROUTE = Route(np.array([[-40.0, -20.0], [40.0, -20.0]]))
FAST = ScenarioParams(seed=2, minutes=0.05, render=False)


@pytest.fixture(scope="module")
def world() -> World:
    """The procedural city of seed 3."""
    return World(WorldParams(seed=3))


def _id(d: Path) -> str:
    return str(json.loads((d / "flight.json").read_text())["id"])


def test_two_default_flights_have_distinct_ids_and_join_one_store(
    world: World, tmp_path: Path
) -> None:
    """The same call into two folders gives two ids (not sim-0001); both ingest into one store."""
    p = ScenarioParams(seed=2, minutes=1 / 60, camera_scale=0.1, drone=DroneParams(alt_m=15.0))
    a = run_flight(world, ROUTE, p, tmp_path / "a")
    b = run_flight(world, ROUTE, p, tmp_path / "b")
    assert a.flight_id != b.flight_id
    assert re.fullmatch(r"sim-[0-9a-f]{10}", a.flight_id) and _id(tmp_path / "a") == a.flight_id
    with Catalog.open(":memory:") as cat:
        got = [ingest_flight_dir(cat, tmp_path / n).status for n in ("a", "b")]
    assert got == ["stored", "stored"]


def test_derived_id_is_a_function_of_inputs_and_folder(world: World, tmp_path: Path) -> None:
    """Re-simulating the same inputs into the same folder gives the same id; a new seed does not."""
    out = tmp_path / "f"
    first = run_flight(world, ROUTE, FAST, out).flight_id
    again = run_flight(world, ROUTE, FAST, out, overwrite=True).flight_id
    other = run_flight(world, ROUTE, ScenarioParams(seed=9, minutes=0.05, render=False), out,
                       overwrite=True).flight_id  # fmt: skip
    assert first == again != other
    expected = derived_id("sim", world.params, False, ROUTE, FAST, out.absolute())
    assert first == expected


def test_given_flight_id_is_used_and_checked(world: World, tmp_path: Path) -> None:
    """flight_id='survey-07' lands in flight.json; an id with a slash is refused."""
    p = ScenarioParams(seed=2, minutes=0.05, render=False, flight_id="survey-07")
    assert run_flight(world, ROUTE, p, tmp_path / "f").flight_id == "survey-07"
    assert _id(tmp_path / "f") == "survey-07"
    for bad in ("a/b", "", ".hidden", "x" * 65):
        with pytest.raises(ParamError, match="expected flight id of 1-64 letters"):
            check_flight_id(bad)


def test_fleets_get_distinct_prefixes_unlike_single_flights(world: World, tmp_path: Path) -> None:
    """Two fleets' ids differ, follow <prefix>-d<k>-s<nnn>, and scenario.json records the prefix."""
    px, py = world.pad_center_m
    route = Route(np.array([[px, py], [px + 40.0, py]]))
    fp = FleetParams(seed=1, n_drones=1, hours=1 / 60, fps=5.0)
    a = run_fleet(world, [route], fp, tmp_path / "a")
    b = run_fleet(world, [route], fp, tmp_path / "b")
    ids_a = [f.flight_id for f in a.flights]
    ids_b = [f.flight_id for f in b.flights]
    assert not set(ids_a) & set(ids_b)
    prefix = json.loads((tmp_path / "a/scenario.json").read_text())["id_prefix"]
    assert re.fullmatch(r"sim-[0-9a-f]{10}", prefix)
    assert ids_a == [f"{prefix}-d1-s001"]
    named = run_fleet(world, [route], FleetParams(seed=1, n_drones=1, hours=1 / 60, fps=5.0,
                                                  id_prefix="east"), tmp_path / "c")  # fmt: skip
    assert [f.flight_id for f in named.flights] == ["east-d1-s001"]
