"""Tests for orthophoto worlds: placement, layers, fine detail and the Aukerman mosaic."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from skyquery.errors import ParamError, RasterError
from skyquery.geo.camera import Pose
from skyquery.sim.agents import Agents, AgentsParams
from skyquery.sim.ortho import OrthoSource
from skyquery.sim.render import Renderer, RenderParams, paper_camera
from skyquery.sim.world import World
from skyquery.sim.worldfile import load_world, world_from_dict

ROOT = Path(__file__).resolve().parents[2]
CLEAN = RenderParams(effects=False, shadows=False)


def _tiny(test_data: Path, **kw: object) -> World:
    d: dict[str, object] = {
        "kind": "orthophoto",
        "image": "ortho_tiny_red_square.png",
        "image_resolution_m": 1.0,
        "detail": 0.0,
        "pad_xy_m": [150.0, 150.0],
        "layers": {"spots": "ortho_tiny_spots.geojson", "lots": "ortho_tiny_lots.geojson"},
        "layers_crs": "local",
    }
    d.update(kw)
    return world_from_dict(d, "tiny", (test_data,))


def test_png_orthophoto_is_centred_on_the_anchor(test_data: Path) -> None:
    """A 40 x 30 px, 1 m/px PNG spans (-20, -15)-(20, 15); its red square renders at (-7, 7.5)."""
    w = _tiny(test_data)
    assert w.ortho is not None and w.ortho.photo.bounds_m == (-20.0, -15.0, 20.0, 15.0)
    assert w.params.size_m == (500.0, 500.0)
    r = Renderer(w, paper_camera(0.25), CLEAN)
    pose = Pose(-7.0, 7.5, 30.0, 0.3)
    img = r.render(pose).astype(int)
    cam = r.camera(pose)
    u, v = cam.ground_to_pixel([[-7.0, 7.5]])[0]
    assert tuple(img[int(v), int(u)]) == pytest.approx((250, 40, 40), abs=3)
    u, v = cam.ground_to_pixel([[-7.0, 0.0]])[0]  # 2.5 m south of the square: grey photo
    assert tuple(img[int(v), int(u)]) == pytest.approx((100, 100, 100), abs=3)
    u, v = cam.ground_to_pixel([[-7.0, 16.5]])[0]  # north of the photo: procedural grass
    assert img[int(v), int(u)][1] > img[int(v), int(u)][2] + 20


def test_geojson_layers_become_spots_and_lots(test_data: Path) -> None:
    """The spot inside the lot belongs to it, the other is kerbside; headings follow long sides."""
    w = _tiny(test_data)
    pl = w.plan
    assert (len(pl.spots), len(pl.lots), pl.spot_lot) == (2, 1, [0, -1])
    assert abs(math.sin(pl.spot_heading_rad[0])) == pytest.approx(1.0)  # 2.5 x 5 m, north
    assert abs(math.cos(pl.spot_heading_rad[1])) == pytest.approx(1.0)  # 6 x 2.4 m, east
    ag = Agents(pl, AgentsParams(seed=1), 1715695200.0, 3600.0)
    s = ag.states(1715695200.0 + 600.0)
    # No street graph: only parked cars (and none moving or walking).
    assert set(s.object_id.tolist()) <= set(ag.parked.object_id.tolist())


def test_fine_detail_adds_texture_but_keeps_the_mean(test_data: Path) -> None:
    """Detail raises the grey photo's local std from 0 to over 5 DN; the mean stays within 2 %."""
    plain = _tiny(test_data)
    rich = _tiny(test_data, detail=1.0)
    r0 = Renderer(plain, paper_camera(0.25), CLEAN).render(Pose(5.0, -5.0, 10.0, 0.0)).copy()
    r1 = Renderer(rich, paper_camera(0.25), CLEAN).render(Pose(5.0, -5.0, 10.0, 0.0))
    g0 = r0[40:230, 40:440].astype(float).mean(axis=2)
    g1 = r1[40:230, 40:440].astype(float).mean(axis=2)
    assert float(g0.std()) < 0.5 and float(g1.std()) > 5.0
    assert float(g1.mean()) == pytest.approx(float(g0.mean()), rel=0.02)


@pytest.mark.parametrize(
    ("kw", "match", "exc"),
    [
        ({"image_resolution_m": None}, "needs image_resolution_m", ParamError),
        ({"image": "nope.png"}, "expected an orthophoto file", RasterError),
        ({"layers": {"roads": "x.geojson"}}, r"unknown \['roads'\]", ParamError),
        ({"colour": 1}, r"unknown \['colour'\]", ParamError),
    ],
)
def test_orthophoto_world_errors(
    test_data: Path, kw: dict[str, object], match: str, exc: type[Exception]
) -> None:
    """Each bad orthophoto world raises with the fault named."""
    with pytest.raises(exc, match=match):
        _tiny(test_data, **kw)


def test_geotiff_orthophoto_is_anchored_at_its_centre(shared_data: Path) -> None:
    """WebODM's 212 px, 0.5 m UTM orthophoto lands centred, 106-110 m across, mostly valid."""
    tif = shared_data / "imagery/webodm_fixtures/orthophoto.tif"
    w = world_from_dict({"kind": "orthophoto", "image": str(tif)}, "webodm")
    assert w.ortho is not None
    x0, y0, x1, y1 = w.ortho.photo.bounds_m
    # 212 px x 0.5003 m = 106.07 m in UTM; the local frame is turned by the meridian
    # convergence (about 1 degree here), so the north-up box around it is a little larger.
    assert 106.0 < x1 - x0 < 110.0 and 106.0 < y1 - y0 < 110.0
    assert (x0 + x1, y0 + y1) == pytest.approx((0.0, 0.0), abs=0.6)
    assert 0.3 < float((w.ortho.photo.rgba[..., 3] > 0).mean()) <= 1.0


@pytest.fixture(scope="module")
def aukerman(shared_data: Path) -> World:
    """The Aukerman park mosaic (0.45 m/px) as a world."""
    return world_from_dict(
        {
            "kind": "orthophoto",
            "seed": 11,
            "image": str(shared_data / "imagery/aukerman_orthomosaic.png"),
            "image_resolution_m": 0.45,
            "pad_xy_m": [-21.0, -29.0],
        },
        "aukerman",
    )


def test_example_aukerman_world_refers_to_the_shared_file(
    shared_data: Path, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """examples/worlds/aukerman_park.json loads the real mosaic via $SKYQUERY_SHARED_DATA."""
    monkeypatch.setenv("SKYQUERY_SHARED_DATA", str(shared_data))
    monkeypatch.chdir(tmp_path)
    w = load_world(ROOT / "examples/worlds/aukerman_park.json")
    assert w.ortho is not None and w.ortho.photo.rgba.shape == (810, 1053, 4)
    assert w.ortho.photo.bounds_m == pytest.approx((-236.925, -182.25, 236.925, 182.25))


def test_aukerman_frame_has_sift_texture_and_the_roof_where_the_camera_puts_it(
    aukerman: World,
) -> None:
    """At 60 m SIFT finds > 1000 keypoints, and the shelter roof lands at its projected pixel."""
    w = aukerman
    assert w.ortho is not None
    photo = w.ortho.photo
    roof_px = (297.5, 305.0)  # the shelter's roof centre, read by hand off the mosaic
    rx, ry = photo.pixel_to_local([roof_px])[0]
    r = Renderer(w, paper_camera(), RenderParams(seed=3))
    pose = Pose(rx + 6.0, ry - 4.0, 60.0, 0.7)
    img = r.render(pose)
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    assert len(cv2.SIFT_create().detect(gray, None)) > 1000
    # Resample the frame back onto the mosaic's pixel grid around the roof, through the
    # camera model, and find the offset that best matches the mosaic itself.
    cam = r.camera(pose)
    blur = cv2.GaussianBlur(gray, (0, 0), 5.0).astype(np.float32)
    cu, cv_ = 297, 305  # mosaic pixel (column, row) at the roof
    jj, ii = np.meshgrid(np.arange(cu - 15, cu + 16), np.arange(cv_ - 15, cv_ + 16))
    centres = np.column_stack([jj.ravel() + 0.5, ii.ravel() + 0.5])
    uv = cam.ground_to_pixel(photo.pixel_to_local(centres)) - 0.5
    back = cv2.remap(
        blur,
        uv[:, 0].reshape(jj.shape).astype(np.float32),
        uv[:, 1].reshape(jj.shape).astype(np.float32),
        cv2.INTER_LINEAR,
    )
    mosaic = cv2.cvtColor(photo.rgba[..., :3], cv2.COLOR_RGB2GRAY).astype(np.float32)
    search = mosaic[cv_ - 25 : cv_ + 26, cu - 25 : cu + 26]
    score = cv2.matchTemplate(search, back, cv2.TM_CCOEFF_NORMED)
    best = np.unravel_index(int(np.argmax(score)), score.shape)
    assert (int(best[0]) - 10, int(best[1]) - 10) == (0, 0)
    assert float(score.max()) > 0.9


def test_fine_detail_is_position_seeded(aukerman: World) -> None:
    """A tile of the Aukerman world is the same from a fresh world and changes with the seed."""
    assert aukerman.ortho is not None
    t = aukerman.tile(0, 10, 10)
    again = World(aukerman.params, aukerman.ortho).tile(0, 10, 10)
    np.testing.assert_array_equal(t, again)
    other = World(
        aukerman.params.__class__(**{**aukerman.params.__dict__, "seed": 12}),
        OrthoSource(aukerman.ortho.photo, aukerman.ortho.plan, 1.0),
    ).tile(0, 10, 10)
    assert not np.array_equal(t, other)
    assert float(np.abs(t.astype(int) - other.astype(int)).mean()) < 25.0
