"""Tests for the object sprites: footprints, shadows, motion, looks, the cache and the pad."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.geo.camera import Camera, Pose
from skyquery.sim.agents import Agents, AgentsParams
from skyquery.sim.objects import CLASS_ID, ObjectStates
from skyquery.sim.render import Renderer, RenderParams, paper_camera
from skyquery.sim.sprite_canvas import SHADOW_KEEP, SpriteLayers, sun_local
from skyquery.sim.sprite_car import CAR_MODELS, CarModel, car_model_index, car_sprite
from skyquery.sim.sprite_people import figure_sprite, walker
from skyquery.sim.sprites import (
    GAIT_CYCLE_M,
    N_PHASES,
    SpriteCache,
    SpriteDrawer,
    car_model_of,
    motion_phase,
    sprite_m_per_px,
)
from skyquery.sim.world import SHADOW_DIR_M, World, WorldParams

CLEAN = RenderParams(effects=False, shadows=False)
U = np.full(8, 0.3, dtype=np.float32)
WALKER = (0.3, 0.5, 1.7)


@pytest.fixture(scope="module")
def world() -> World:
    """The procedural city of seed 3."""
    return World(WorldParams(seed=3))


def _objects(
    cls: str, xy: list[tuple[float, float]], heading: float, size: tuple[float, float, float],
    rgb: tuple[int, int, int], first_id: int = 1,
) -> ObjectStates:  # fmt: skip
    n = len(xy)
    return ObjectStates(
        np.arange(first_id, first_id + n),
        np.full(n, CLASS_ID[cls]),
        np.array([p[0] for p in xy]),
        np.array([p[1] for p in xy]),
        np.full(n, heading),
        np.full(n, size[0]),
        np.full(n, size[1]),
        np.full(n, size[2]),
        np.tile(np.array(rgb, np.uint8), (n, 1)),
    )


def _local_coords(sp: SpriteLayers) -> tuple[np.ndarray, np.ndarray]:
    cv = sp.canvas
    a = cv.a0_m + (np.arange(cv.width_px) + 0.5) * cv.m_per_px
    b = cv.b0_m - (np.arange(cv.height_px) + 0.5) * cv.m_per_px
    return np.meshgrid(a, b)


@pytest.mark.parametrize("model", CAR_MODELS, ids=[m.name for m in CAR_MODELS])
def test_car_sprite_footprint_is_the_objects_size(model: CarModel) -> None:
    """Each body style's painted footprint is the object's length and width within a pixel."""
    r = 0.02
    sp = car_sprite(model, 4.61, 1.83, 1.5, (200, 40, 40), 0.0, r, shadows=False)
    cover = sp.alpha >= 128
    along_px = np.flatnonzero(cover.any(axis=0))
    across_px = np.flatnonzero(cover.any(axis=1))
    assert (along_px[-1] - along_px[0] + 1) * r == pytest.approx(4.61, abs=r)
    assert (across_px[-1] - across_px[0] + 1) * r == pytest.approx(1.83, abs=r)
    # Without shadows the ground keeps exactly what the car does not cover.
    keep = sp.layers[..., 3].astype(int)
    assert np.abs(keep - (255 - sp.alpha.astype(int))).max() <= 1


def test_rendered_car_spans_its_size_in_image_pixels(world: World) -> None:
    """A 4.5 x 1.8 m car seen from 30 m covers L/gsd x W/gsd image pixels within one pixel."""
    r = Renderer(world, paper_camera(0.5), CLEAN)
    pose = Pose(10.0, 20.0, 30.0, math.pi / 2)  # image x points east, y south
    imgs = []
    for rgb in ((250, 250, 250), (5, 5, 5)):
        car = _objects("car", [(10.3, 19.8)], 0.0, (4.5, 1.8, 1.5), rgb)
        imgs.append(r.render(pose, car).astype(int))
    # Glass is the same in both colours, so paint alone differs: the bumpers and mirrors.
    diff = np.abs(imgs[0] - imgs[1]).max(axis=2)
    mask = diff > 10
    cols, rows = np.flatnonzero(mask.any(axis=0)), np.flatnonzero(mask.any(axis=1))
    gsd = r.camera(pose).ground_sample_distance_m()
    assert cols[-1] - cols[0] + 1 == pytest.approx(4.5 / gsd, abs=1.0)
    assert rows[-1] - rows[0] + 1 == pytest.approx(1.8 / gsd, abs=1.0)
    u, v = r.camera(pose).ground_to_pixel([[10.3, 19.8]])[0]
    assert (cols[0] + cols[-1] + 1) / 2 == pytest.approx(u, abs=0.75)
    assert (rows[0] + rows[-1] + 1) / 2 == pytest.approx(v, abs=0.75)


def test_walker_shadow_reaches_the_heads_projection_along_the_sun() -> None:
    """A 1.7 m walker's shadow ends 1.6 m x |SHADOW_DIR| + the head's 0.1 m radius away."""
    heading = 0.7
    r = 0.01
    sp = figure_sprite(walker(0.3, 0.5, 1.7, (90, 90, 90), U, 0.0), 0.5, 0.25, 1.7, heading, r)
    a, b = _local_coords(sp)
    keep = sp.layers[..., 3] / 255.0
    shadow = (sp.alpha == 0) & (keep < 1 - (1 - SHADOW_KEEP) / 2)
    da, db = sun_local(heading)
    d = math.hypot(da, db)
    assert d == pytest.approx(math.hypot(*SHADOW_DIR_M))
    proj = (a * da + b * db) / d
    assert proj[shadow].max() == pytest.approx(1.6 * d + 0.1, abs=2 * r)
    # The shadow lies down-sun: its points are on the shadow side of the walker.
    assert np.median(proj[shadow]) > 0.3
    # In the full shadow the ground keeps SHADOW_KEEP of its light.
    assert keep[shadow].min() == pytest.approx(SHADOW_KEEP, abs=0.02)


def test_car_shadow_falls_down_sun_no_longer_than_its_height_casts() -> None:
    """A car's ground shadow lies towards SHADOW_DIR (15 deg) and reaches at most H x |d| out."""
    heading = -1.1
    r = 0.02
    sp = car_sprite(CAR_MODELS[0], 4.5, 1.8, 1.5, (120, 120, 120), heading, r)
    a, b = _local_coords(sp)
    keep = sp.layers[..., 3] / 255.0
    cast = (sp.alpha == 0) & (keep < 0.8)
    da, db = sun_local(heading)
    d = math.hypot(da, db)
    proj = (a * da + b * db) / d
    body = proj[sp.alpha >= 128].max()
    reach = proj[cast].max() - body
    # The roof is inset from the footprint, so the tip falls short of the full H x |d|.
    assert 0.25 * 1.5 * d < reach <= 1.5 * d + 2 * r
    angle = math.atan2(float(b[cast].mean()), float(a[cast].mean())) - math.atan2(db, da)
    assert abs(math.remainder(angle, 2 * math.pi)) < math.radians(15)
    # Behind the car, away from the sun, there is at most the faint contact shadow.
    assert keep[(sp.alpha == 0) & (proj < proj[sp.alpha >= 128].min())].min() > 0.75


def test_walker_legs_swing_with_the_distance_walked() -> None:
    """A quarter cycle in, the left shoe is ahead; three quarters in, the right one is."""
    r = 0.01

    def covered(phase: float, a_m: float, b_m: float) -> bool:
        sp = figure_sprite(walker(0.3, 0.5, 1.7, (90, 90, 90), U, phase), 0.5, 0.25, 1.7, 0.0, r)
        col, row = sp.canvas.to_px(a_m, b_m)
        return bool(sp.alpha[int(row), int(col)] > 128)

    assert covered(0.25, 0.40, 0.11) and not covered(0.25, 0.40, -0.11)
    assert covered(0.75, 0.40, -0.11) and not covered(0.75, 0.40, 0.11)
    # The phase advances one step per GAIT_CYCLE_M / N_PHASES metres along the heading.
    step = GAIT_CYCLE_M / N_PHASES
    p0 = motion_phase(1, 5, 0.0, 0.0, math.pi / 2, GAIT_CYCLE_M)
    p1 = motion_phase(1, 5, 0.0, 3 * step + step / 2, math.pi / 2, GAIT_CYCLE_M)
    p2 = motion_phase(1, 5, 7.0, 3 * step + step / 2, math.pi / 2, GAIT_CYCLE_M)
    assert (p1 - p0) % N_PHASES in (3, 4) and p2 == p1


def test_sprites_are_a_function_of_the_seed_and_object_id(world: World) -> None:
    """The same seed renders identical frames; another seed gives other looks."""
    objs = ObjectStates.concat(
        [
            _objects("car", [(2.0, 1.0), (2.0, 4.0)], 0.3, (4.5, 1.8, 1.5), (185, 188, 190)),
            _objects("pedestrian", [(-3.0, 0.0)], 2.0, (0.3, 0.5, 1.7), (150, 60, 60), 10),
            _objects("cyclist", [(-3.0, 3.0)], -1.0, (1.75, 0.6, 1.7), (60, 60, 150), 20),
        ]
    )
    pose = Pose(0.0, 0.0, 25.0, 1.0)
    a = Renderer(world, paper_camera(0.25), RenderParams(seed=1)).render(pose, objs).copy()
    b = Renderer(world, paper_camera(0.25), RenderParams(seed=1)).render(pose, objs).copy()
    assert np.array_equal(a, b)
    models_1 = [car_model_of(1, i, 4.55) for i in range(40)]
    models_2 = [car_model_of(2, i, 4.55) for i in range(40)]
    assert models_1 == [car_model_of(1, i, 4.55) for i in range(40)]
    assert sum(x != y for x, y in zip(models_1, models_2, strict=True)) > 15


def test_body_styles_follow_the_table_shares() -> None:
    """Over 4000 cars of the mean length, each style's share is its table share within 0.03."""
    counts = np.bincount([car_model_index(u, 4.55) for u in np.linspace(0, 1, 4000)], minlength=5)
    shares = np.array([m.share for m in CAR_MODELS])
    assert np.abs(counts / counts.sum() - shares / shares.sum()).max() < 0.03
    # Long cars lean to SUVs, vans and pickups; short ones to hatchbacks.
    long_ = np.bincount([car_model_index(u, 4.9) for u in np.linspace(0, 1, 4000)], minlength=5)
    short = np.bincount([car_model_index(u, 4.2) for u in np.linspace(0, 1, 4000)], minlength=5)
    assert long_[2] + long_[3] + long_[4] > short[2] + short[3] + short[4]
    assert short[1] > long_[1]


def test_parked_cars_keep_the_fleets_colour_mix(world: World) -> None:
    """Roof colours of the agents' parked cars are about 79 % white, black, grey or silver."""
    agents = Agents(world.plan, AgentsParams(seed=3, n_moving_cars=0, n_pedestrians=0), 0.0, 60.0)
    st = agents.states(30.0)
    cars = st.select(st.cls == CLASS_ID["car"])
    assert len(cars) > 150
    drawer = SpriteDrawer(seed=3)
    neutral, roofs, styles = 0, [], set()
    n = min(len(cars), 500)
    for k in range(n):
        oid, rgb = int(cars.object_id[k]), tuple(int(c) for c in cars.rgb[k])
        size = (float(cars.length_m[k]), float(cars.width_m[k]), float(cars.height_m[k]))
        sp = drawer.sprite(0, oid, 0.0, 0.0, 0.0, size, rgb, 0.04, shadows=False)  # type: ignore[arg-type]
        style = car_model_of(3, oid, size[0])
        styles.add(style)
        m = next(m for m in CAR_MODELS if m.name == style)
        # The roof's centre, on the car's axis.
        f = (m.roof_front_f + m.roof_rear_f) / 2
        col, row = sp.canvas.to_px(size[0] * (0.5 - f), 0.0)
        roof = sp.layers[int(row), int(col), :3].astype(int)
        roofs.append(roof)
        neutral += int(roof.max() - roof.min() < 30)
        # The paint varies per car by a few per cent around the object's colour.
        assert np.abs(roof - np.array(rgb)).max() <= 0.2 * max(rgb) + 12
    assert neutral / n == pytest.approx(0.79, abs=0.08)
    assert styles == {m.name for m in CAR_MODELS}
    white = [r.mean() for r, c in zip(roofs, cars.rgb[:n], strict=True) if c.min() > 220]
    assert len(white) > 50 and np.std(white) > 2.0


def test_cache_builds_each_sprite_once_and_stays_within_its_bytes() -> None:
    """A parked car is built once over many frames, a walker once per phase; eviction holds."""
    drawer = SpriteDrawer(seed=4, cache=SpriteCache(max_bytes=2**20))
    H = np.array([[25.0, 0.0, 160.0], [0.0, -25.0, 90.0], [0.0, 0.0, 1.0]])
    img = np.full((180, 320, 3), 90, np.uint8)
    car = _objects("car", [(0.0, 0.0)], 0.5, (4.5, 1.8, 1.5), (30, 60, 140))
    for _ in range(5):
        drawer.draw(img, H, car, gsd_m=0.04)
    assert drawer.cache.builds == 1
    for k in range(40):  # 40 x 0.1 m: about three gait cycles
        drawer.draw(
            img,
            H,
            _objects("pedestrian", [(0.1 * k, 2.0)], 0.0, (0.3, 0.5, 1.7), (90, 90, 90), 9),
            0.04,
        )
    assert drawer.cache.builds == 1 + N_PHASES
    for k in range(60):  # many cars: the cache evicts the oldest
        drawer.draw(
            img,
            H,
            _objects("car", [(0.0, 0.0)], 0.1 * k, (4.5, 1.8, 1.5), (200, 0, 0), 100 + k),
            0.04,
        )
    assert drawer.cache.nbytes <= drawer.cache.max_bytes


def test_sprite_resolution_is_the_coarsest_power_of_two_at_least_as_fine_as_the_camera() -> None:
    """1 cm x 2^k m/px, at most the ground sample distance (finest 1 cm, coarsest 32 cm)."""
    assert sprite_m_per_px(0.038) == pytest.approx(0.02)
    assert sprite_m_per_px(0.04) == pytest.approx(0.04)
    assert sprite_m_per_px(0.003) == pytest.approx(0.01)
    assert sprite_m_per_px(5.0) == pytest.approx(0.32)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: sprite_m_per_px(0.0), "ground sample distance must be a positive number, got 0.0"),
        (lambda: sprite_m_per_px(float("nan")), "positive number, got nan"),
        (lambda: SpriteCache(max_bytes=1000), "at least 1 MiB, got 1000"),
    ],
)
def test_bad_sprite_parameters_are_refused(call: object, match: str) -> None:
    """Impossible resolutions and cache sizes raise ParamError naming the value."""
    with pytest.raises(ParamError, match=match):
        call()  # type: ignore[operator]


def test_aruco_pad_still_detects_with_people_and_a_car_beside_it(world: World) -> None:
    """With walkers, a cyclist and a car just off the pad, its marker is found at its centre."""
    px, py = world.pad_center_m
    objs = ObjectStates.concat(
        [
            _objects("pedestrian", [(px + 1.4, py), (px, py - 1.5)], 0.4, WALKER, (180, 50, 50)),
            _objects("cyclist", [(px - 2.0, py + 1.0)], 2.5, (1.75, 0.6, 1.7), (50, 50, 180), 10),
            _objects("car", [(px + 4.5, py - 2.0)], 1.2, (4.5, 1.8, 1.5), (25, 25, 28), 20),
        ]
    )  # fmt: skip
    r = Renderer(world, paper_camera(), RenderParams(seed=4))
    pose = Pose(px + 1.0, py - 0.5, 12.0, 0.7)
    bare = r.render(pose, t_s=3.0, frame_idx=2).copy()
    img = r.render(pose, objs, t_s=3.0, frame_idx=2)
    assert (np.abs(img.astype(int) - bare).max(axis=2) > 40).sum() > 2000  # they are drawn
    det = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(world.aruco_dict), cv2.aruco.DetectorParameters()
    )
    corners, ids, _ = det.detectMarkers(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY))
    assert ids is not None and ids.ravel().tolist() == [world.aruco_id]
    found = corners[0][0].mean(axis=0) + 0.5
    expected = Camera(r.intrinsics, pose).ground_to_pixel([[px, py]])[0]
    assert float(np.hypot(*(found - expected))) < 1.5
