"""The world's layers beside each flight: georeferenced 0/255 masks that read back exactly."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from shapely.geometry import Point

from skyquery.geo.grid import Grid
from skyquery.geo.raster import read_png
from skyquery.sim.drone import Route
from skyquery.sim.fleet import FleetParams, run_fleet
from skyquery.sim.layers import LAYERS, layer_grid, write_layers
from skyquery.sim.scenario import ScenarioParams, run_flight
from skyquery.sim.world import World, WorldParams

ROUTE = Route(np.array([[-40.0, -20.0], [40.0, -20.0]]))


@pytest.fixture(scope="module")
def world() -> World:
    """The procedural city of seed 3 (600 x 600 m)."""
    return World(WorldParams(seed=3))


@pytest.fixture(scope="module")
def flight(world: World, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 3 s fast-mode flight over the world."""
    out = tmp_path_factory.mktemp("layers") / "f"
    run_flight(world, ROUTE, ScenarioParams(seed=1, minutes=0.05, render=False), out)
    return out


def _value(png: Path, grid: Grid, xy: tuple[float, float]) -> float:
    """The mask at a point, as Import reads it: read_png onto ``grid``, 255 -> 1."""
    v = read_png(png, grid) >= 127.5
    i, j = grid.cell_of([xy[0]], [xy[1]])
    return float(v[int(i[0]), int(j[0])])


def test_crosswalks_read_back_one_inside_and_zero_on_the_road_beside(
    world: World, flight: Path
) -> None:
    """crosswalks.png is 1 at a crosswalk's centre and 0 on the road 5.5 m beyond it."""
    pl = world.plan
    grid = Grid((-300.0, -300.0), 0.5, (1200, 1200))
    c = pl.crosswalks[0].centroid
    beside = (c.x, c.y + 5.5)
    assert not any(g.contains(Point(beside)) for g in pl.crosswalks)
    assert pl.carriageway.contains(Point(beside))
    png = flight / "layers/crosswalks.png"
    assert _value(png, grid, (c.x, c.y)) == 1.0
    assert _value(png, grid, beside) == 0.0
    assert _value(flight / "layers/roads.png", grid, beside) == 1.0


def test_cycle_lane_keeps_its_width_and_reads_zero_outside(world: World, flight: Path) -> None:
    """cycling-lanes.png is 1 across the 1.8 m lane (4 cells of 0.5 m) and 0 2 m beside it."""
    lane = world.plan.cycle_lanes[0]
    x0, y0, x1, y1 = lane.bounds
    assert x1 - x0 == pytest.approx(1.8)  # a north-south lane
    grid = Grid((-300.0, -300.0), 0.5, (1200, 1200))
    mask = read_png(flight / "layers/cycling-lanes.png", grid) >= 127.5
    i, _ = grid.cell_of([x0], [(y0 + y1) / 2])
    row = mask[int(i[0])]
    xs = grid.origin_m[0] + (np.arange(grid.n_cols) + 0.5) * 0.5
    near = (xs > x0 - 3.0) & (xs < x1 + 3.0)
    inside = (xs > x0) & (xs < x1)
    assert int(inside.sum()) == 4
    np.testing.assert_array_equal(row[near], inside[near])
    assert _value(flight / "layers/cycling-lanes.png", grid, (x1 + 2.0, (y0 + y1) / 2)) == 0.0


def test_parking_stalls_and_world_files(world: World, flight: Path) -> None:
    """A stall's centre is 1; a building's is 0 in every layer; each .pgw is the 0.5 m grid."""
    grid = layer_grid(world)
    assert (grid.cell_m, grid.shape) == (0.5, (1200, 1200))
    s = world.plan.spots[0].centroid
    b = world.plan.buildings[0].centroid
    assert _value(flight / "layers/parking-stalls.png", grid, (s.x, s.y)) == 1.0
    for name in LAYERS:
        assert _value(flight / f"layers/{name}.png", grid, (b.x, b.y)) == 0.0, name
        pgw = (flight / f"layers/{name}.pgw").read_text().split()
        assert [float(v) for v in pgw] == [0.5, 0.0, 0.0, -0.5, -299.75, 299.75]
    files = json.loads((flight / "flight.json").read_text())["extra"]["files"]
    assert {f"layers/{n}.png" for n in LAYERS} <= set(files)


def test_big_world_gets_coarser_cells_not_huge_files() -> None:
    """A 10 km wide world is drawn at 10000 / 8192 m cells, 8192 px a side at most."""
    wide = SimpleNamespace(bounds_m=(-5000.0, -300.0, 5000.0, 300.0))
    g = layer_grid(wide)  # type: ignore[arg-type]
    assert g.cell_m == pytest.approx(10000.0 / 8192) and g.shape == (492, 8192)


def test_each_fleet_flight_has_the_layers(world: World, tmp_path: Path) -> None:
    """Every sortie directory holds the layers, the same bytes as OUT/world/layers/."""
    px, py = world.pad_center_m
    route = Route(np.array([[px, py], [px + 40.0, py]]))
    fp = FleetParams(seed=1, n_drones=2, hours=1 / 60, stagger_minutes=0.25, fps=5.0)
    res = run_fleet(world, [route], fp, tmp_path / "fleet")
    assert len(res.flights) == 2
    ref = tmp_path / "fleet/world/layers"
    names = sorted(p.name for p in ref.iterdir())
    assert names == sorted(f"{n}.{e}" for n in LAYERS for e in ("png", "pgw"))
    for f in res.flights:
        for n in names:
            assert (f.out_dir / "layers" / n).read_bytes() == (ref / n).read_bytes()


def test_write_layers_lists_what_it_wrote(world: World, tmp_path: Path) -> None:
    """write_layers returns the PNG and world file of each of the four layers, in order."""
    names = write_layers(world, tmp_path)
    assert names == [f"{n}.{e}" for n in LAYERS for e in ("png", "pgw")]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)
