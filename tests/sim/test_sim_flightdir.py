"""Tests for flight-directory compatibility: read_flight_dir, write_csv and store ingest."""

from __future__ import annotations

import io
import json
from pathlib import Path

import av
import numpy as np
import pytest

from skyquery.errors import FlightFormatError
from skyquery.flight.io import read_flight_dir
from skyquery.flight.telemetry.csv import read_csv, write_csv
from skyquery.sim.drone import DroneParams, Route
from skyquery.sim.scenario import ScenarioParams, run_flight
from skyquery.sim.world import World, WorldParams
from skyquery.store import Catalog
from skyquery.store.ingest import ingest_flight_dir

ROUTE = Route(np.array([[-40.0, -20.0], [40.0, -20.0]]))


@pytest.fixture(scope="module")
def world() -> World:
    """The procedural city of seed 3."""
    return World(WorldParams(seed=3))


def test_rendered_flight_reads_and_ingests_with_the_file_telemetry(
    world: World, tmp_path: Path
) -> None:
    """A 2 s rendered flight reads as a video flight and ingests; stored telemetry = file."""
    p = ScenarioParams(
        seed=2,
        minutes=2 / 60,
        camera_scale=0.1,
        flight_id="sim-ingest",
        drone=DroneParams(alt_m=15.0),
    )
    run_flight(world, ROUTE, p, tmp_path / "f")
    fd = read_flight_dir(tmp_path / "f")
    assert fd.media_kind == "video" and fd.groundtruth_dir == tmp_path / "f/groundtruth"
    assert fd.flight.extra["render"] is True
    assert (fd.flight.camera.width_px, fd.flight.camera.height_px) == (192, 108)
    with av.open(str(fd.video_path)) as c:
        assert sum(1 for _ in c.decode(video=0)) == 60
    with Catalog.open(":memory:") as cat:
        res = ingest_flight_dir(cat, tmp_path / "f")
        assert (res.status, res.telemetry_rows, res.media.frame_count) == ("stored", 21, 60)
        stored = cat.get_telemetry("sim-ingest")
    from_file = read_csv(tmp_path / "f/telemetry.csv")
    for name in ("t", "lon", "lat", "alt_m", "yaw_deg"):
        np.testing.assert_array_equal(getattr(stored, name), getattr(from_file, name))
    assert sorted(stored.extra) == ["battery_pct", "speed_mps"]
    for name, col in from_file.extra.items():
        np.testing.assert_array_equal(stored.extra[name], col)


def test_fast_flight_is_marked_and_reads_without_media(world: World, tmp_path: Path) -> None:
    """Fast mode writes extra.render = false; it reads only with require_media=False."""
    run_flight(world, ROUTE, ScenarioParams(seed=2, minutes=0.1, render=False), tmp_path)
    meta = json.loads((tmp_path / "flight.json").read_text())
    assert meta["extra"]["render"] is False
    with pytest.raises(FlightFormatError, match="expected a video"):
        read_flight_dir(tmp_path)
    fd = read_flight_dir(tmp_path, require_media=False)
    assert fd.media_kind == "none" and len(fd.telemetry) == 61


def test_telemetry_file_is_write_csv_output_and_stable(world: World, tmp_path: Path) -> None:
    """telemetry.csv is write_csv's format: re-reading and re-writing gives the same bytes."""
    run_flight(world, ROUTE, ScenarioParams(seed=4, minutes=0.1, render=False), tmp_path)
    raw = (tmp_path / "telemetry.csv").read_text(encoding="utf-8")
    assert raw.splitlines()[0] == "t,lon,lat,alt_m,yaw_deg,speed_mps,battery_pct"
    assert raw.splitlines()[1].startswith("1715695200.000000,")
    buf = io.StringIO()
    write_csv(read_csv(tmp_path / "telemetry.csv"), buf)
    assert buf.getvalue() == raw


def test_low_altitude_flight_keeps_its_altitude_in_telemetry(world: World, tmp_path: Path) -> None:
    """A 15 m flight's barometric altitude stays within 2 m of 15 m (0.5 m drift std)."""
    p = ScenarioParams(seed=3, minutes=0.1, render=False, drone=DroneParams(alt_m=15.0))
    run_flight(world, ROUTE, p, tmp_path)
    tel = read_csv(tmp_path / "telemetry.csv")
    assert float(np.abs(tel.alt_m - 15.0).max()) < 2.0
