"""The photo path with ground control points: the weighted solve, check points, the report.

Simulated photos (a 3-line lawn-mower over the simulator's city, GPS biased by 2.5 m as a
consumer receiver is) give the truth: with 5 GCPs marked at 1 px the poses are measured
against the true ones, and against the alignment without GCPs. The real Toledo photos check
that a GCP list moves the alignment onto the surveyed frame.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from skyquery.align.gcp_file import Gcp, GcpList, read_gcp_list, utm_crs_text, write_gcp_list
from skyquery.align.gcp_report import (
    GCP_REPORT_JSON,
    gcp_report,
    hold_out_checkpoints,
    read_photo_gcps,
    write_gcp_report,
)
from skyquery.align.photo_ba import (
    ControlPoints,
    Landmarks,
    bundle_adjust,
    control_points,
    ray_ground_xy,
)
from skyquery.align.photo_types import PhotoAlignParams, PhotoSet
from skyquery.align.photos import (
    PhotoAlignment,
    align_loaded,
    align_photos,
    load_photos,
    match_pairs,
)
from skyquery.errors import ParamError
from skyquery.geo.camera import Camera, Intrinsics, Pose
from skyquery.geo.crs import Region
from skyquery.sim import Renderer, RenderParams, World, WorldParams, paper_camera
from skyquery.sim.gcp import observe_gcps, place_gcps

#: The receiver's slowly varying error (m), the same on every photo of a short survey.
GPS_BIAS_M = (2.0, -1.5)
PARAMS = PhotoAlignParams(scale=1.0, sift_features=1500)


@dataclass
class SimPhotos:
    """Simulated photos with their true poses, and the world they were taken over."""

    photos: PhotoSet
    truth: list[Pose]
    intr: Intrinsics
    world: World


def _sim_photos() -> SimPhotos:
    """15 nadir photos at 70 m (960 x 540, 63 deg): 3 lines flown east, west, east."""
    world = World(WorldParams(seed=1))
    intr = paper_camera(0.5)
    rng = np.random.default_rng(5)
    truth, t = [], []
    for line, y in enumerate((-30.0, 0.0, 30.0)):
        xs = np.arange(-40.0, 41.0, 20.0)
        yaw = 0.0 if line % 2 == 0 else math.pi
        for k, x in enumerate(xs if line % 2 == 0 else xs[::-1]):
            truth.append(Pose(float(x), y, 70.0 + rng.normal(0, 0.3), yaw + rng.normal(0, 0.02)))
            t.append(line * 40.0 + k * 5.0)
    r = Renderer(world, intr, RenderParams(seed=3))
    images = [r.render(p, t_s=0.0, frame_idx=k).copy() for k, p in enumerate(truth)]
    xy = np.array([[p.x_m, p.y_m] for p in truth])
    gps = xy + GPS_BIAS_M + rng.normal(0, 0.3, xy.shape)
    alt = np.array([p.h_m for p in truth]) + 2.0 + rng.normal(0, 0.3, len(truth))
    photos = PhotoSet(
        root=Path("sim_photos"),
        files=tuple(f"SIM_{k:04d}.JPG" for k in range(len(truth))),
        region=world.region,
        t=1.7e9 + np.array(t),
        gps_xy_m=gps,
        alt_m=alt,
        intrinsics=intr,
        images=images,
        scale_xy=np.ones(2),
    )
    return SimPhotos(photos, truth, intr, world)


@pytest.fixture(scope="module")
def sim() -> SimPhotos:
    """The simulated photo set."""
    return _sim_photos()


@pytest.fixture(scope="module")
def pairs(sim: SimPhotos):  # type: ignore[no-untyped-def]
    """Its pair matches (shared by every alignment here)."""
    return match_pairs(sim.photos, PARAMS)


@pytest.fixture(scope="module")
def gcp_file(sim: SimPhotos, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """5 control and 2 check points marked at 1 px, written in UTM (gcp_list.txt)."""
    pts = place_gcps(sim.truth, sim.intr, 7, seed=2, min_views=2)
    labels = [f"gcp{k + 1}" for k in range(5)] + ["chk1", "chk2"]
    names = [(f, None) for f in sim.photos.files]
    gcps = observe_gcps(pts, labels, sim.truth, names, sim.intr, noise_px=1.0, seed=4)
    r = sim.world.region
    d = tmp_path_factory.mktemp("gcp")
    return write_gcp_list(d / "gcp_list.txt", gcps, r, utm_crs_text(r.anchor_lon, r.anchor_lat))


@pytest.fixture(scope="module")
def aligned(sim: SimPhotos, pairs, gcp_file: Path) -> tuple[PhotoAlignment, PhotoAlignment]:  # type: ignore[no-untyped-def]
    """The alignment without GCPs and with them."""
    gcp = read_gcp_list(gcp_file, sim.world.region)
    return (
        align_loaded(sim.photos, pairs, PARAMS),
        align_loaded(sim.photos, pairs, PARAMS, gcp=gcp),
    )


def _ground_error_m(al: PhotoAlignment, sim: SimPhotos) -> np.ndarray:
    """Per photo, the mean ground distance over a 5 x 5 pixel grid: solved vs true pose."""
    w, h = sim.intr.width_px, sim.intr.height_px
    g = np.stack(np.meshgrid(np.linspace(0, w, 5), np.linspace(0, h, 5)), -1).reshape(-1, 2)
    out = []
    for p, t in zip(al.poses, sim.truth, strict=True):
        a = Camera(al.intrinsics, p).pixel_to_ground(g)
        b = Camera(sim.intr, t).pixel_to_ground(g)
        out.append(float(np.mean(np.hypot(*(a - b).T))))
    return np.array(out)


def test_exact_marks_recover_the_true_poses_under_biased_gps() -> None:
    """Exact keypoints and GCPs (no images): the solve returns the truth despite a 2.5 m GPS bias.

    Without the GCPs the same solve keeps the bias, which no match can see.
    """
    intr = paper_camera(0.5)
    rng = np.random.default_rng(1)
    truth = np.array(
        [[x, y, 70.0 + rng.normal(0, 0.5), yaw] for y, yaw in ((-25, 0.0), (25, math.pi))
         for x in (-40.0, -20.0, 0.0, 20.0, 40.0)]
    )  # fmt: skip
    n = len(truth)
    ground = rng.uniform([-60, -45], [60, 45], (400, 2))
    photo, lm, uv = [], [], []
    for i, p in enumerate(truth):
        cam = Camera(intr, Pose(*p))
        q = cam.ground_to_pixel(ground)
        ok = (q[:, 0] > 0) & (q[:, 0] < 960) & (q[:, 1] > 0) & (q[:, 1] < 540)
        photo += [i] * int(ok.sum())
        lm += np.nonzero(ok)[0].tolist()
        uv.append(q[ok])
    lm_arr = np.unique(np.array(lm), return_inverse=True)[1]
    lms = Landmarks(np.array(photo), lm_arr, np.vstack(uv), int(lm_arr.max()) + 1)
    ps = PhotoSet(
        Path("exact"), tuple(f"P{i}.JPG" for i in range(n)), Region("exact", 8.68, 50.11),
        np.arange(n) * 5.0, truth[:, :2] + GPS_BIAS_M, truth[:, 2] + 2.0, intr, [], np.ones(2),
    )  # fmt: skip
    gcp_xy = np.array([[-50.0, -35.0], [50.0, -35.0], [0.0, 0.0], [-50.0, 35.0], [50.0, 35.0]])
    cp, cuv = [], []
    for i, p in enumerate(truth):
        q = Camera(intr, Pose(*p)).ground_to_pixel(gcp_xy)
        for k in np.nonzero((q[:, 0] > 0) & (q[:, 0] < 960) & (q[:, 1] > 0) & (q[:, 1] < 540))[0]:
            cp.append((i, k))
            cuv.append(q[k])
    ci = np.array(cp)
    control = ControlPoints(ci[:, 0], np.array(cuv), gcp_xy[ci[:, 1]], np.zeros(len(ci)), 1.0)
    p = PhotoAlignParams(fit_distortion=False)
    yaw0 = truth[:, 3] + 0.03
    pose, _, _ = bundle_adjust(ps, lms, yaw0, p, control)
    assert np.abs(pose[:, :3] - truth[:, :3]).max() < 0.01
    assert np.abs(np.angle(np.exp(1j * (pose[:, 3] - truth[:, 3])))).max() < 1e-4
    plain, _, _ = bundle_adjust(ps, lms, yaw0, p)
    assert np.median(plain[:, :2] - truth[:, :2], axis=0) == pytest.approx(GPS_BIAS_M, abs=0.05)


def test_ray_at_a_height_by_hand() -> None:
    """Heading north at 100 m, the ray (0.1, -0.2) meets a point 20 m up 8 m E, 16 m N."""
    g = ray_ground_xy(
        np.array([[0.1, -0.2]]), np.array([[0.0, 0.0, 100.0, math.pi / 2]]), np.zeros(2),
        np.array([20.0]),
    )  # fmt: skip
    assert g[0] == pytest.approx([8.0, 16.0], abs=1e-12)


def test_gcps_beat_gps_against_the_truth(
    sim: SimPhotos, aligned: tuple[PhotoAlignment, PhotoAlignment]
) -> None:
    """With 5 GCPs at 1 px the median ground error is under 0.15 m; GPS alone leaves ~2.5 m."""
    plain, with_gcp = aligned
    e0 = np.median(_ground_error_m(plain, sim))
    e1 = np.median(_ground_error_m(with_gcp, sim))
    assert e0 > 1.5  # the receiver's bias, which no image match can see
    assert e1 < 0.15
    assert e1 < e0 / 10


def test_report_residuals_and_check_points(
    sim: SimPhotos, aligned: tuple[PhotoAlignment, PhotoAlignment]
) -> None:
    """Control residuals are about the 1 px noise; held-out check points are within 0.2 m."""
    rep = gcp_report(aligned[1])
    assert sorted(p.label for p in rep.role("control")) == [f"gcp{k}" for k in range(1, 6)]
    assert sorted(p.label for p in rep.role("check")) == ["chk1", "chk2"]
    ctl = rep.summary("control")
    assert 0.3 < ctl["rms_px"] < 3.0
    assert ctl["horizontal_rmse_m"] < 0.2
    chk = rep.summary("check")
    assert chk["horizontal_rmse_m"] < 0.2
    assert chk["x"]["n"] == 2 and chk["z"]["n"] == 2
    assert abs(chk["z"]["rmse_m"]) < 1.5  # nadir stereo on short baselines: heights are weak
    assert rep.flagged == ()
    # The surveyed points are the simulator's truth (to the file's 0.1 mm).
    g = {p.label: p for p in rep.points}
    assert g["gcp1"].z_m == 0.0 and len(g["gcp1"].images) >= 2


def test_a_mismarked_gcp_is_flagged_and_down_weighted(
    sim: SimPhotos, pairs, gcp_file: Path
) -> None:  # type: ignore[no-untyped-def]
    """A GCP marked 40 px off in every image is flagged; the others are not and accuracy holds."""
    gcp = read_gcp_list(gcp_file, sim.world.region)
    bad = GcpList(
        gcp.crs_text,
        tuple(
            Gcp(g.label, g.x_m, g.y_m, g.z_m, g.u_px + 40.0, g.v_px, g.image) if g.label == "gcp2"
            else g
            for g in gcp.gcps
        ),
        region=gcp.region,
    )  # fmt: skip
    al = align_loaded(sim.photos, pairs, PARAMS, gcp=bad)
    rep = gcp_report(al)
    assert rep.flagged == ("gcp2",)
    assert {p.label: p for p in rep.points}["gcp2"].rms_px > 20
    assert np.median(_ground_error_m(al, sim)) < 0.3


def test_report_json_and_table(
    aligned: tuple[PhotoAlignment, PhotoAlignment], tmp_path: Path
) -> None:
    """gcp_report.json holds every point and both summaries; the table has a row per point."""
    rep = write_gcp_report(aligned[1], tmp_path)
    d = json.loads((tmp_path / GCP_REPORT_JSON).read_text())
    assert [p["label"] for p in d["points"]] == [p.label for p in rep.points]
    assert d["crs"].startswith("WGS84 UTM") and d["sigma_px"] == 1.0
    assert d["check"]["horizontal_rmse_m"] == pytest.approx(
        rep.summary("check")["horizontal_rmse_m"]
    )
    lines = rep.table_lines()
    assert len(lines) == 1 + len(rep.points) + 2
    assert lines[-1].lstrip().startswith("check points: 2")


def test_hold_out_the_inner_points(gcp_file: Path, sim: SimPhotos) -> None:
    """--checkpoints K turns the K control points nearest the centroid into check points."""
    gcp = read_gcp_list(gcp_file, sim.world.region)
    pts = gcp.points_m()
    ctl = [lb for lb in gcp.labels if not lb.startswith("chk")]
    c = np.mean([v[:2] for v in pts.values()], axis=0)
    nearest = min(ctl, key=lambda lb: math.hypot(pts[lb][0] - c[0], pts[lb][1] - c[1]))
    held = read_photo_gcps(gcp_file, sim.photos, checkpoints=1)
    assert f"chk{nearest}" in held.labels and nearest not in held.labels
    with pytest.raises(ParamError, match=r"expected --checkpoints in \[0, 4\].*got 5"):
        hold_out_checkpoints(gcp, 5)


def test_rows_naming_other_images_are_reported_not_used(sim: SimPhotos) -> None:
    """Observations of images outside the set are not used; a list naming none is an error."""
    r = sim.world.region
    g = GcpList(
        "EPSG:4326",
        (
            Gcp("a", 0.0, 0.0, 181.0, 480.0, 270.0, "sim_0003.jpg"),
            Gcp("a", 0.0, 0.0, 181.0, 480.0, 270.0, "video.mp4", 12),
            Gcp("b", 5.0, 0.0, 180.0, 480.0, 270.0, "OTHER.JPG"),
        ),
        region=r,
    )
    ctl, photo, z0 = control_points(g, sim.photos.files, 1.0)
    assert photo.tolist() == [3, -1, -1]  # file names match case-insensitively
    assert ctl is not None and len(ctl) == 1 and z0 == 181.0
    with pytest.raises(ParamError, match="expected GCP rows naming photos of the set"):
        control_points(GcpList("EPSG:4326", g.gcps[1:]), sim.photos.files, 1.0)


def test_report_needs_gcps(aligned: tuple[PhotoAlignment, PhotoAlignment]) -> None:
    """Asking for the report of an alignment made without GCPs is a one-line error."""
    with pytest.raises(ParamError, match="made with ground control points"):
        gcp_report(aligned[0])


# ----- real photos ------------------------------------------------------------------------


def test_toledo_gcps_move_the_alignment_onto_the_surveyed_frame(
    shared_data: Path, tmp_path: Path
) -> None:
    """Points of the plain alignment, surveyed 5 m east and 3 m south, pull the poses there."""
    toledo = shared_data / "imagery" / "toledo_photos"
    for k in range(79, 87):
        (tmp_path / f"DJI_00{k}.JPG").symlink_to(toledo / f"DJI_00{k}.JPG")
    params = PhotoAlignParams(scale=0.125, sift_features=1000)
    photos = load_photos(tmp_path, params)
    pairs = match_pairs(photos, params)
    plain = align_loaded(photos, pairs, params)
    # Four points: the image centres of photos 0, 3, 4 and 7 on the plain alignment's
    # ground, marked in every photo that sees them.
    intr = plain.intrinsics
    gcps = []
    for j, src in enumerate((0, 3, 4, 7)):
        c = np.array([[intr.cx, intr.cy]])
        xy = Camera(intr, plain.poses[src]).pixel_to_ground(c)[0]
        for i, p in enumerate(plain.poses):
            uv = Camera(intr, p).ground_to_pixel(xy[None])[0]
            if 50 < uv[0] < intr.width_px - 50 and 50 < uv[1] < intr.height_px - 50:
                gcps.append(Gcp(f"p{j}", xy[0] + 5.0, xy[1] - 3.0, 180.0, *uv, photos.files[i]))
    gcp_path = write_gcp_list(tmp_path / "gcp_list.txt", gcps, photos.region, "WGS84 UTM 17N")
    al = align_photos(tmp_path, params, gcp=gcp_path)  # reads the file into the photos' region
    shift = np.array(
        [[a.x_m - b.x_m, a.y_m - b.y_m] for a, b in zip(al.poses, plain.poses, strict=True)]
    )
    assert np.median(shift, axis=0) == pytest.approx([5.0, -3.0], abs=0.3)
    rep = gcp_report(al)
    assert rep.summary("control")["horizontal_rmse_m"] < 0.3
    assert rep.flagged == ()


def test_pair_matches_do_not_depend_on_what_ran_before(sim: SimPhotos, pairs) -> None:  # type: ignore[no-untyped-def]
    """OpenCV's RANSAC draws from one process-wide generator: left as an earlier test
    left it (seed 2 here), the GCP solve of this photo set diverged to 7 m. match_pairs
    seeds it, so the matches are those of a fresh process."""
    import cv2

    cv2.setRNGSeed(2)
    rng = np.random.default_rng(0)
    cv2.findHomography(rng.random((20, 2)), rng.random((20, 2)), cv2.RANSAC)
    again = match_pairs(sim.photos, PARAMS)
    assert [(p.i, p.j) for p in again] == [(p.i, p.j) for p in pairs]
    for a, b in zip(again, pairs, strict=True):
        assert np.array_equal(a.kp_i, b.kp_i) and np.array_equal(a.kp_j, b.kp_j)
        assert np.array_equal(a.H_i_to_j, b.H_i_to_j)
