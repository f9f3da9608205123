"""Simulated ground control points: placement, hand-computed projections, the flight's file."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from skyquery.align.gcp_file import read_gcp_list, utm_crs_text
from skyquery.errors import ParamError
from skyquery.flight.groundtruth import read_poses
from skyquery.flight.io import read_flight_dir
from skyquery.geo.camera import Camera, Intrinsics, Pose
from skyquery.sim.gcp import (
    GCP_LIST_TXT,
    GcpSimParams,
    observe_gcps,
    place_gcps,
    write_flight_gcps,
)
from skyquery.sim.render import paper_camera

ROOT = Path(__file__).resolve().parents[2]
WORLD = ROOT / "examples/worlds/city_small.json"
ROUTE = ROOT / "examples/worlds/routes/survey_200m.json"
#: The paper camera's focal length: 960 px over tan(63 deg / 2).
FX = 960.0 / math.tan(math.radians(31.5))


@pytest.mark.parametrize(
    ("yaw_rad", "expected_uv"),
    [
        # Heading north: east is right, north is up.
        (math.pi / 2, (960.0 + FX * 10 / 100, 540.0 - FX * 20 / 100)),
        # Heading east: east is up, north is left.
        (0.0, (960.0 - FX * 20 / 100, 540.0 - FX * 10 / 100)),
        # Heading south: east is left, north is down.
        (-math.pi / 2, (960.0 - FX * 10 / 100, 540.0 + FX * 20 / 100)),
    ],
)
def test_projection_by_hand(yaw_rad: float, expected_uv: tuple[float, float]) -> None:
    """The point (10, 20) m under a camera at (0, 0), 100 m up, lands where the sums say."""
    (g,) = observe_gcps(
        np.array([[10.0, 20.0]]), ["gcp1"], [Pose(0.0, 0.0, 100.0, yaw_rad)],
        [("video.mp4", 7)], paper_camera(), noise_px=0.0,
    )  # fmt: skip
    assert (g.u_px, g.v_px) == pytest.approx(expected_uv, abs=1e-9)
    assert (g.label, g.x_m, g.y_m, g.z_m, g.image, g.frame) == (
        "gcp1", 10.0, 20.0, 0.0, "video.mp4", 7
    )  # fmt: skip


def test_points_outside_the_margin_are_not_marked() -> None:
    """A point 5 px inside the border is not marked with a 20 px margin, one at 25 px is."""
    intr = Intrinsics.from_fov(1000, 500, 60.0)
    pose = Pose(0.0, 0.0, 50.0, math.pi / 2)
    cam = Camera(intr, pose)
    pts = cam.pixel_to_ground(np.array([[5.0, 250.0], [25.0, 250.0]]))
    g = observe_gcps(pts, ["a", "b"], [pose], [("x.jpg", None)], intr, 0.0, margin_px=20.0)
    assert [x.label for x in g] == ["b"]
    assert g[0].u_px == pytest.approx(25.0, abs=1e-6)


def test_pixel_noise_has_the_stated_deviation() -> None:
    """Marks of one point in 2000 poses scatter around the truth with std 1.5 px per axis."""
    intr = paper_camera(0.5)
    rng = np.random.default_rng(0)
    poses = [
        Pose(float(x), float(y), 60.0, float(a))
        for x, y, a in zip(
            rng.uniform(-5, 5, 2000), rng.uniform(-5, 5, 2000), rng.uniform(-3, 3, 2000),
            strict=True,
        )
    ]  # fmt: skip
    names = [("video.mp4", k) for k in range(2000)]
    noisy = observe_gcps(np.zeros((1, 2)), ["g"], poses, names, intr, 1.5, seed=3)
    exact = observe_gcps(np.zeros((1, 2)), ["g"], poses, names, intr, 0.0)
    d = np.array([[a.u_px - b.u_px, a.v_px - b.v_px] for a, b in zip(noisy, exact, strict=True)])
    assert len(d) == 2000
    assert d.std(axis=0) == pytest.approx([1.5, 1.5], rel=0.06)
    assert np.abs(d.mean(axis=0)).max() < 0.1


def test_placement_is_spread_and_seen() -> None:
    """Points lie where >= 2 photos see them and are spread: no two closer than 15 m."""
    intr = paper_camera(0.5)
    poses = [Pose(float(x), float(y), 70.0, 0.0) for y in (-30, 0, 30) for x in (-40, 0, 40)]
    pts = place_gcps(poses, intr, 6, seed=1, min_views=2)
    assert pts.shape == (6, 2)
    views = np.zeros(6, dtype=int)
    for p in poses:
        uv = Camera(intr, p).ground_to_pixel(pts)
        views += (uv[:, 0] > 20) & (uv[:, 0] < 940) & (uv[:, 1] > 20) & (uv[:, 1] < 520)
    assert views.min() >= 2
    d = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    assert d[np.triu_indices(6, 1)].min() > 15.0
    assert np.array_equal(pts, place_gcps(poses, intr, 6, seed=1, min_views=2))
    with pytest.raises(ParamError, match="room for 500 ground control points"):
        place_gcps(poses, intr, 500, seed=1, spacing_m=10.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_gcps": 0}, r"GCP count in \[1, 100\], got 0"),
        ({"noise_px": -1.0}, "pixel noise >= 0 px, got -1.0"),
        ({"noise_px": math.nan}, "pixel noise >= 0 px"),
        ({"frame_stride": 0}, "frame_stride must be >= 1"),
    ],
)
def test_params_reject(kwargs: dict[str, float], match: str) -> None:
    """Bad survey settings are refused with what was expected."""
    with pytest.raises(ParamError, match=match):
        GcpSimParams(**kwargs)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 15 s fast-mode flight with 4 GCPs marked without noise."""
    from skyquery.cli.app import main

    out = tmp_path_factory.mktemp("gcp_flight") / "f"
    code = main(
        [
            "simulate", "--world", str(WORLD), "--route", str(ROUTE), "--minutes", "0.25",
            "--fast", "--fps", "10", "--gcps", "4", "--gcp-noise-px", "0", "--out", str(out),
        ]
    )  # fmt: skip
    assert code == 0
    return out


def test_flight_gcp_list_is_the_true_projection(flight: Path) -> None:
    """Every row of the flight's gcp_list.txt is its point's projection through the true pose."""
    fd = read_flight_dir(flight, require_media=False)  # the file is in flight.json's list
    assert GCP_LIST_TXT in json.loads((flight / "flight.json").read_text())["extra"]["files"]
    gcp = read_gcp_list(flight / GCP_LIST_TXT, fd.flight.region)
    assert gcp.crs_text == utm_crs_text(fd.flight.region.anchor_lon, fd.flight.region.anchor_lat)
    assert sorted(gcp.labels) == ["gcp1", "gcp2", "gcp3", "gcp4"]
    tp = read_poses(flight / "groundtruth")
    by_frame = {int(f): k for k, f in enumerate(tp.frame_idx)}
    for g in gcp.gcps:
        assert g.image == "video.mp4" and g.frame is not None
        k = by_frame[g.frame]
        pose = Pose(float(tp.x_m[k]), float(tp.y_m[k]), float(tp.h_m[k]), float(tp.yaw_rad[k]))
        uv = Camera(fd.flight.camera, pose).ground_to_pixel([[g.x_m, g.y_m]])[0]
        # The file keeps 0.1 mm in UTM and 0.001 px: the round trip is exact to ~0.01 px.
        assert (g.u_px, g.v_px) == pytest.approx(tuple(uv), abs=0.01)
    per_point = {lb: sum(g.label == lb for g in gcp.gcps) for lb in gcp.labels}
    assert min(per_point.values()) >= 5


def test_too_many_points_for_the_flight_is_one_line_error(flight: Path) -> None:
    """A survey that does not fit the ground seen says so, and leaves the flight as it was."""
    before = (flight / GCP_LIST_TXT).read_bytes()
    with pytest.raises(ParamError, match=r"room for 100 ground control points.*without gcp_list"):
        write_flight_gcps(flight, GcpSimParams(n_gcps=100, spacing_m=40.0))
    assert (flight / GCP_LIST_TXT).read_bytes() == before


def test_force_replaces_a_flight_with_gcps(flight: Path, cli) -> None:  # type: ignore[no-untyped-def]
    """A previous output holding gcp_list.txt is the simulator's own, so --force replaces it."""
    code, _, err = cli(
        "simulate", "--world", WORLD, "--route", ROUTE, "--minutes", "0.1", "--fast",
        "--fps", "5", "--out", flight, "--force",
    )  # fmt: skip
    assert code == 0, err
    assert not (flight / GCP_LIST_TXT).exists()


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--gcps", "-1"], r"expected --gcps in \[0, 100\], got -1"),
        (["--gcps", "101"], r"expected --gcps in \[0, 100\], got 101"),
        (["--gcp-noise-px", "-0.5"], r"expected --gcp-noise-px in \[0, 100\], got -0.5"),
    ],
)
def test_cli_bad_gcp_options(cli, tmp_path: Path, args: list[str], match: str) -> None:  # type: ignore[no-untyped-def]
    """Bad --gcps / --gcp-noise-px values are one error line and nothing is written."""
    code, _, err = cli(
        "simulate", "--world", WORLD, "--route", ROUTE, "--out", tmp_path / "o", *args
    )
    assert code == 2
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1
    assert re.search(match, err)
    assert not (tmp_path / "o").exists()
