"""Tests for scenarios: the flight directory, fast mode, determinism and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import av
import numpy as np
import pytest
import shapely
from shapely import wkt

from skyquery.flight.model import Flight
from skyquery.sim.drone import DroneParams, Route
from skyquery.sim.scenario import ScenarioParams, run_flight
from skyquery.sim.world import World, WorldParams

ROOT = Path(__file__).resolve().parents[2]
ROUTE = Route(np.array([[-60.0, -20.0], [60.0, -20.0], [60.0, 20.0], [-60.0, 20.0]]), loop=True)
GT_FILES = (
    "telemetry.csv",
    "groundtruth/poses.csv",
    "groundtruth/footprints.csv",
    "groundtruth/objects.csv",
    "groundtruth/world/spots.csv",
    "groundtruth/world/parked_intervals.csv",
    "groundtruth/world/jaywalks.csv",
    "groundtruth/world/cycle_lane_stops.csv",
    "layers/crosswalks.png",
    "layers/cycling-lanes.pgw",
)


@pytest.fixture(scope="module")
def world() -> World:
    """The procedural city of seed 3."""
    return World(WorldParams(seed=3))


def test_fast_mode_is_byte_identical_for_one_seed(world: World, tmp_path: Path) -> None:
    """Two fast runs with seed 5 write the same bytes; seed 6 changes the telemetry."""
    p = ScenarioParams(seed=5, minutes=1.0, render=False)
    a = run_flight(world, ROUTE, p, tmp_path / "a")
    run_flight(world, ROUTE, p, tmp_path / "b")
    run_flight(world, ROUTE, ScenarioParams(seed=6, minutes=1.0, render=False), tmp_path / "c")
    for f in GT_FILES:
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    assert (tmp_path / "a/telemetry.csv").read_bytes() != (
        tmp_path / "c/telemetry.csv"
    ).read_bytes()
    assert not (tmp_path / "a/video.mp4").exists()
    assert a.n_frames == 1800 and len(a.telemetry) == 601
    assert a.n_object_rows > 1000


def test_flight_directory_contents(world: World, tmp_path: Path) -> None:
    """flight.json round-trips, CSV headers are as specified, and row counts follow the rates."""
    run_flight(world, ROUTE, ScenarioParams(seed=1, minutes=0.5, render=False), tmp_path)
    f = Flight.from_dict(json.loads((tmp_path / "flight.json").read_text()))
    assert (f.camera.width_px, f.camera.height_px, round(f.camera.fov_x_deg, 6)) == (
        1920,
        1080,
        63.0,
    )
    assert f.fps == 30.0
    tel = (tmp_path / "telemetry.csv").read_text().splitlines()
    assert tel[0].startswith("t,lon,lat,alt_m,yaw_deg")
    assert len(tel) == 1 + 301
    poses = (tmp_path / "groundtruth/poses.csv").read_text().splitlines()
    assert poses[0] == "frame_idx,t,x_m,y_m,h_m,yaw_rad,pitch_rad,roll_rad"
    assert len(poses) == 1 + 900
    assert poses[1].startswith("0,1715695200.000000,-60.0000,-20.0000,60.0000,0.000000")
    objs = (tmp_path / "groundtruth/objects.csv").read_text().splitlines()
    assert objs[0].startswith("frame_idx,object_id,cls,x_m,y_m,heading_rad,length_m,width_m,x0_px")


def test_parked_cars_in_objects_sit_in_their_spots(world: World, tmp_path: Path) -> None:
    """Every parked car seen in frame 0 is inside the spot its interval names."""
    run_flight(world, ROUTE, ScenarioParams(seed=2, minutes=0.1, render=False), tmp_path)
    gt = tmp_path / "groundtruth"
    spots = {}
    for line in (gt / "world/spots.csv").read_text().splitlines()[1:]:
        sid, _, _, _, _, poly = line.split(",", 5)
        spots[int(sid)] = wkt.loads(poly.strip('"'))
    parked = np.loadtxt(gt / "world/parked_intervals.csv", delimiter=",", skiprows=1, ndmin=2)
    spot_of = {int(r[0]): int(r[1]) for r in parked}
    n = 0
    for line in (gt / "objects.csv").read_text().splitlines()[1:]:
        fr, oid, cls, x, y = line.split(",")[:5]
        if fr == "0" and int(oid) in spot_of:
            assert cls == "car"
            assert spots[spot_of[int(oid)]].contains(shapely.Point(float(x), float(y)))
            n += 1
    assert n > 5


def test_rendered_flight_writes_a_decodable_video(world: World, tmp_path: Path) -> None:
    """A 3 s rendered flight at 15 m with a 480 x 270 camera decodes to 90 frames."""
    p = ScenarioParams(seed=1, minutes=0.05, camera_scale=0.25, drone=DroneParams(alt_m=15.0))
    res = run_flight(world, ROUTE, p, tmp_path)
    with av.open(str(tmp_path / "video.mp4")) as c:
        frames = [fr.to_ndarray(format="rgb24") for fr in c.decode(video=0)]
    assert res.n_frames == len(frames) == 90
    assert frames[0].shape == (270, 480, 3)
    assert float(frames[45].std()) > 10.0


def test_cli_simulate_fast_and_bad_world(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """``skyquery simulate --fast`` writes a flight; a missing world file exits 2."""
    route = ROOT / "examples/worlds/routes/survey_200m.json"
    code, out, _ = cli(
        "simulate",
        "--world",
        ROOT / "examples/worlds/city_small.json",
        "--route",
        route,
        "--minutes",
        "0.1",
        "--out",
        tmp_path / "f",
        "--fast",
    )
    assert code == 0
    assert "180 frames" in out and "61 telemetry rows" in out
    assert (tmp_path / "f/groundtruth/poses.csv").is_file()
    code, _, err = cli(
        "simulate", "--world", tmp_path / "nope.json", "--route", route, "--out", tmp_path / "g"
    )
    assert code == 2 and "expected a world file" in err


def test_cli_simulate_help_has_an_example(cli) -> None:  # type: ignore[no-untyped-def]
    """The command's help carries an Example block."""
    code, out, _ = cli("simulate", "--help")
    assert code == 0 and "Example:" in out
