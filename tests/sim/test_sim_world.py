"""Tests for the world: parameters, vector layers and the lazily tiled basemap."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely

from skyquery.errors import ParamError
from skyquery.sim.world import World, WorldParams

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"size_m": (400.0, 600.0)}, "at least 500 x 500"),
        ({"resolution_m": 0.001}, "resolution_m must be in"),
        ({"tile_px": 500}, "power of two"),
        ({"lot_fraction": 0.8, "park_fraction": 0.5}, "sum <= 1"),
        ({"block_m": 20.0}, "block_m must be in"),
        ({"anchor_lat": 95.0}, "anchor_lat"),
    ],
)
def test_world_params_reject_bad_values(kw: dict[str, object], match: str) -> None:
    """Each invalid world parameter raises ParamError naming the fault."""
    with pytest.raises(ValueError, match=match):
        WorldParams(**kw)  # type: ignore[arg-type]


def test_world_json_rejects_unknown_keys(tmp_path: Path) -> None:
    """A world file with an unknown key is refused with the key and the file named."""
    p = tmp_path / "w.json"
    p.write_text(json.dumps({"seed": 1, "colour": "red"}))
    with pytest.raises(ParamError, match=r"w\.json.*unknown \['colour'\]"):
        WorldParams.from_json(p)


def test_example_worlds_load() -> None:
    """Both shipped example worlds parse, with their seeds and sizes."""
    a = WorldParams.from_json(ROOT / "examples/worlds/city_small.json")
    b = WorldParams.from_json(ROOT / "examples/worlds/suburb_parks.json")
    assert (a.seed, a.size_m, b.seed, b.size_m) == (7, (600.0, 600.0), 21, (800.0, 600.0))


@pytest.fixture(scope="module")
def world() -> World:
    """The procedural city of seed 3."""
    return World(WorldParams(seed=3))


def test_spots_have_standard_sizes_and_sit_where_they_belong(world: World) -> None:
    """Lot stalls are 2.5 x 5.0 m inside their lot; kerb stalls 6.0 x 2.4 m on the road."""
    pl = world.plan
    lot = np.asarray(pl.spot_lot)
    areas = shapely.area(np.asarray(pl.spots, dtype=object))
    assert (lot >= 0).sum() > 100 and (lot < 0).sum() > 50
    np.testing.assert_allclose(areas[lot >= 0], 12.5, atol=1e-6)
    np.testing.assert_allclose(areas[lot < 0], 14.4, atol=1e-6)
    for s, k in zip(pl.spots, pl.spot_lot, strict=True):
        if k >= 0:
            assert pl.lots[k].contains(s)
        else:
            assert pl.carriageway.buffer(1e-6).contains(s)


def test_crosswalks_lie_on_the_carriageway_at_junctions(world: World) -> None:
    """Every crosswalk is on the road, 3 m deep, touching a junction box."""
    pl = world.plan
    boxes = shapely.union_all(pl.junctions)
    for c in pl.crosswalks:
        assert pl.carriageway.buffer(1e-6).contains(c)
        x0, y0, x1, y1 = c.bounds
        assert min(x1 - x0, y1 - y0) == pytest.approx(3.0)
        assert c.distance(boxes) < 1e-6


def test_tiles_are_deterministic_and_stitch(world: World) -> None:
    """A tile from a fresh world equals the cached one; a window is its tiles side by side."""
    t = world.tile(0, 11, 12)
    fresh = World(WorldParams(seed=3)).tile(0, 11, 12)
    np.testing.assert_array_equal(t, fresh)
    win = world.window(0, 11, 12, 12, 12)
    np.testing.assert_array_equal(win[:, :512], t)
    np.testing.assert_array_equal(win[:, 512:], world.tile(0, 12, 12))
    assert not np.array_equal(t, World(WorldParams(seed=4)).tile(0, 11, 12))


def test_tile_cache_is_bounded() -> None:
    """The LRU keeps at most twice ``cache_tiles`` tiles."""
    w = World(WorldParams(seed=1, tile_px=64, cache_tiles=4))
    for i in range(20):
        w.tile(0, i, 0)
    assert len(w._cache) == 8


def test_toml_world_equals_its_json_twin() -> None:
    """examples/worlds/suburb_parks.toml gives the same WorldParams as the JSON file."""
    from skyquery.sim.worldfile import load_world

    a = load_world(ROOT / "examples/worlds/suburb_parks.toml").params
    b = WorldParams.from_file(ROOT / "examples/worlds/suburb_parks.json")
    assert a == b and a.seed == 21 and a.size_m == (800.0, 600.0)


def test_bad_toml_world_names_the_file(tmp_path: Path) -> None:
    """A TOML syntax error is a ParamError naming the file."""
    from skyquery.sim.worldfile import load_world

    p = tmp_path / "w.toml"
    p.write_text("seed = = 3\n")
    with pytest.raises(ParamError, match=r"w\.toml: expected TOML"):
        load_world(p)


def test_toml_route_reads() -> None:
    """The shipped TOML route has 4 waypoints and is 680 m long."""
    from skyquery.sim.drone import Route

    r = Route.from_file(ROOT / "examples/worlds/routes/fleet_east_west.toml")
    assert r.waypoints_m.shape == (4, 2) and r.length_m == 680.0
