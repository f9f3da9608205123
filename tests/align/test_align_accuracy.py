"""Accuracy across methods and flights: OrthoimageSIFT, fast-no-flow, bias estimation,
multi-flight convergence, and the global groups' linking and thinning."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skyquery.align import (
    AlignParams,
    DirectGeoRef,
    FastAligner,
    GlobalGroups,
    OrthoimageSIFT,
    frame_errors_m,
)
from skyquery.align.bias import CompassBias
from skyquery.align.ortho import orthoimage
from skyquery.align.stable import ClosedGroups
from skyquery.geo.camera import Camera
from skyquery.sim import World, WorldParams


def _errors(fl, out, idx):  # type: ignore[no-untyped-def]
    H = np.stack([o.H_img_to_world for o in out])
    return frame_errors_m(fl.intr, H, [fl.truth[k] for k in idx])


def _closed(xyz, desc):  # type: ignore[no-untyped-def]
    n = len(xyz)
    return ClosedGroups(
        np.asarray(xyz, dtype=np.float64),
        np.asarray(desc, dtype=np.float32),
        np.full(n, 3, dtype=np.int64),
        np.full(n, -1, dtype=np.int64),
    )


def test_ortho_sift_matches_simulator_truth_where_gps_is_metres_off(noisy_flight) -> None:  # type: ignore[no-untyped-def]
    """Against the world's own basemap, OrthoimageSIFT is within 0.15 m; direct is > 1 m."""
    fl = noisy_flight
    gsd = Camera(fl.intr, fl.truth[0]).ground_sample_distance_m()
    img, H = orthoimage(World(WorldParams(seed=1)), (-100.0, -45.0, 100.0, 45.0), gsd)
    idx = list(range(0, 180, 18))
    a = OrthoimageSIFT(fl.intr, img, H, AlignParams(scale=1.0))
    out = [a.push(k, float(fl.t[k]), fl.images[k], fl.fixes[k]) for k in idx]
    assert all(o.reason == "ok" for o in out)
    assert float(np.max(_errors(fl, out, idx))) < 0.15
    d = DirectGeoRef(fl.intr)
    direct = [d.push(k, float(fl.t[k]), None, fl.fixes[k]) for k in idx]
    assert float(np.median(_errors(fl, direct, idx))) > 1.0


def test_fast_no_flow_runs_sift_on_every_frame_and_matches_truth(clean_flight) -> None:  # type: ignore[no-untyped-def]
    """Without optical flow every frame is a key frame, and exact telemetry gives < 0.15 m."""
    fl = clean_flight
    idx = list(range(30))
    a = FastAligner(fl.intr, AlignParams(scale=1.0, use_flow=False))
    out = [a.push(k, float(fl.t[k]), fl.images[k], fl.fixes[k]) for k in idx]
    assert a.name == "fast-no-flow" and all(o.method == "fast-no-flow" for o in out)
    assert a.n_key_frames == 30
    assert float(np.median(_errors(fl, out, idx))) < 0.15


def test_compass_bias_is_estimated_from_image_flow_against_gps_course(noisy_flight) -> None:  # type: ignore[no-untyped-def]
    """The 2.5 degree compass bias of the simulated drone is recovered to within 0.5 degree."""
    fl = noisy_flight
    a = FastAligner(fl.intr, AlignParams(scale=1.0, bias_min_baseline_m=50.0))
    for k in range(len(fl.t)):
        a.push(k, float(fl.t[k]), fl.images[k], fl.fixes[k])
    # Truth: how far the compass reads from the true heading (constant bias + white noise).
    d = [
        math.remainder(f.yaw_rad - p.yaw_rad, 2 * math.pi)
        for f, p in zip(fl.fixes, fl.truth, strict=True)
    ]
    true_bias = float(np.median(d))
    assert abs(abs(math.degrees(true_bias)) - 2.5) < 0.2
    assert a.compass.ready
    assert abs(math.degrees(a.compass.value_rad + true_bias)) < 0.5


def test_error_after_three_flights_is_below_the_error_after_one(flight_factory) -> None:  # type: ignore[no-untyped-def]
    """Global groups kept over three flights with independent GPS errors halve the error."""
    groups = GlobalGroups()
    medians = []
    for i, seed in enumerate((11, 12, 13)):
        fl = flight_factory(
            True, seconds=36.0, fps=3.0, seed=seed, cam_scale=1 / 6, t0_s=i * 86400.0
        )
        a = FastAligner(fl.intr, AlignParams(scale=1.0), groups)
        idx = list(range(len(fl.t)))
        out = [a.push(k, float(fl.t[k]), fl.images[k], fl.fixes[k]) for k in idx]
        a.close()
        medians.append(float(np.median(_errors(fl, out, idx))))
    assert medians[2] < 0.5 * medians[0]
    assert medians[2] < 1.0


def test_compass_bias_of_hand_made_displacements() -> None:
    """Displacements turned by +3 and +1 degrees average (length-weighted) to +2 degrees."""
    b = CompassBias(min_baseline_m=15.0)
    for deg in (3.0, 1.0):
        a = math.radians(deg)
        assert b.add((10.0, 0.0), (10.0 * math.cos(a), 10.0 * math.sin(a)))
    assert not b.add((10.0, 0.0), (0.0, 10.0))  # 90 degrees apart: not the same motion
    assert math.degrees(b.value_rad) == pytest.approx(2.0, abs=1e-9)


def test_link_gates_by_position_then_takes_the_mutual_nearest_descriptor() -> None:
    """A look-alike 5 m away is not linked; the true group 0.5 m away is, one to one."""
    g = GlobalGroups()
    desc = np.zeros((3, 128), dtype=np.float32)
    desc[:, 0] = 100.0
    desc[2, 1] = 300.0  # a different feature
    g.merge(_closed([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [0.0, 1.0, 0.0]], desc), 0.1, 250.0)
    q_desc = np.zeros((2, 128), dtype=np.float32)
    q_desc[:, 0] = 100.0
    q_desc[0, 0] = 110.0
    # Both queries sit near group 0; query 1's descriptor is the nearer (10 vs 0).
    out = g.link(np.array([[0.5, 0.0], [0.3, 0.0]]), q_desc, radius_m=2.0, T_f=250.0)
    assert out.tolist() == [-1, 0]  # mutual: group 0's nearest descriptor is query 1's
    out = g.link(np.array([[4.0, 0.0]]), q_desc[1:], radius_m=2.0, T_f=250.0)
    assert out.tolist() == [1]
    # Groups updated after ``before_t`` are not candidates.
    g2 = GlobalGroups()
    g2.merge(_closed([[0.0, 0.0, 0.0]], desc[:1]), 0.1, 250.0, t=100.0)
    q = np.array([[0.0, 0.0]])
    assert g2.link(q, q_desc[1:], 2.0, 250.0, before_t=90.0).tolist() == [-1]
    assert g2.link(q, q_desc[1:], 2.0, 250.0, before_t=110.0).tolist() == [0]


def test_global_groups_keep_exact_means_past_their_initial_capacity() -> None:
    """Merging 200 groups (beyond the 64 preallocated) keeps every position and count exact."""
    g = GlobalGroups()
    rng = np.random.default_rng(5)
    xyz = np.column_stack([np.arange(200) * 10.0, np.zeros(200), np.zeros(200)])
    g.merge(_closed(xyz, rng.normal(size=(200, 128))), 1.5, 250.0)
    assert len(g) == 200
    np.testing.assert_allclose(g.xyz_m, xyz)
    assert g.count.tolist() == [1] * 200


def test_prune_keeps_the_most_seen_groups_of_each_cell() -> None:
    """Three groups in one 2 m cell and one alone: per_cell=1 keeps the twice-seen one."""
    g = GlobalGroups()
    desc = np.zeros((4, 128), dtype=np.float32)
    xyz = [[0.2, 0.2, 0.0], [0.8, 0.2, 0.0], [1.5, 1.5, 0.0], [9.0, 9.0, 0.0]]
    g.merge(_closed(xyz, desc), 0.01, 1.0)
    g.merge(_closed([[0.8, 0.2, 0.0]], desc[:1]), 0.01, 1.0)  # joins group 1
    assert g.count.tolist() == [1, 2, 1, 1]
    assert g.prune(2.0, 1) == 2
    assert g.xyz_m[:, :2].tolist() == [[0.8, 0.2], [9.0, 9.0]]
    assert g.count.tolist() == [2, 1]
