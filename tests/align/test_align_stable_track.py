"""LK on a capped, well-spread subset of the stable groups; the rest carried at key frames."""

from __future__ import annotations

import cv2
import numpy as np

from skyquery.align import AlignParams, FastAligner, frame_errors_m
from skyquery.align.keypoints import Keypoints
from skyquery.align.stable import StableGroups

W, H = 320, 180


def _texture(seed: int = 5) -> np.ndarray:
    """A smooth random texture, larger than the frames cut from it."""
    rng = np.random.default_rng(seed)
    noise = rng.uniform(0, 255, (H + 80, W + 80)).astype(np.float32)
    return cv2.GaussianBlur(noise, (0, 0), 2.0)


def _frame(tex: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """The texture seen with the camera moved so that content shifts by (+dx, +dy) px."""
    M = np.array([[1.0, 0.0, dx - 40.0], [0.0, 1.0, dy - 40.0]])
    img = cv2.warpAffine(tex, M, (W, H), flags=cv2.INTER_LINEAR)
    return np.clip(img * 1.6 - 80.0, 0, 255).astype(np.uint8)


def _groups(xy: np.ndarray) -> StableGroups:
    sg = StableGroups(AlignParams())
    sg.add(
        Keypoints(xy.astype(np.float64), np.zeros((len(xy), 128), np.float32)),
        np.ones(len(xy), bool),
    )
    return sg


def test_parked_groups_are_carried_to_the_next_key_frame_by_the_tracked_motion() -> None:
    """12 of 40 groups tracked over 10 frames of (1.5, -0.8) px; all 40 land within 0.1 px."""
    tex = _texture()
    rng = np.random.default_rng(1)
    xy = np.column_stack([rng.uniform(40, W - 40, 40), rng.uniform(30, H - 30, 40)])
    sg = _groups(xy)
    frames = [_frame(tex, 1.5 * k, -0.8 * k) for k in range(11)]
    sg.new_key(frames[0], 12)
    assert sg.n_tracked == 12
    for k in range(1, 11):
        sg.track(frames[k - 1], frames[k])
        assert not sg.lost.any()
        assert int(sg.seen.sum()) == 12  # parked groups are not seen between key frames
    parked = ~sg.tracked
    np.testing.assert_allclose(sg.xy[parked], xy[parked], atol=1e-4)  # they waited
    sg.carry(frames[10])
    assert sg.seen.all()
    np.testing.assert_allclose(sg.xy, xy + [15.0, -8.0], atol=0.1)


def test_parked_groups_that_left_the_view_are_closed_at_the_key_frame() -> None:
    """A 60 px move left: the groups within 60 px of the left edge are closed at the key frame."""
    tex = _texture()
    xy = np.array([[30.0 + 20 * i, 40.0 + 10 * (i % 10)] for i in range(13)])
    sg = _groups(xy)
    frames = [_frame(tex, -6.0 * k, 0.0) for k in range(11)]
    sg.new_key(frames[0], 6)
    gone = xy[:, 0] - 60.0 < 1.0
    for k in range(1, 11):
        sg.track(frames[k - 1], frames[k])
    assert np.all(sg.lost == (gone & sg.lost))  # only groups that left are lost
    n_before = len(sg)
    sg.carry(frames[10])
    assert len(sg) == n_before - int(gone.sum())
    assert not sg.lost.any() and np.all(sg.xy[:, 0] > 1.0)


def test_new_key_spreads_the_tracked_groups_and_prefers_linked_ones() -> None:
    """Cap 10 over 10 groups in one grid cell and 7 alone: 1 per cell, then the cell's best 2."""
    crowd = np.column_stack([np.linspace(5, 35, 10), np.full(10, 10.0)])  # cell (0, 0)
    lone = np.column_stack([40.0 * np.arange(1, 8) + 5, np.full(7, 10.0)])  # cells 1..7
    sg = _groups(np.vstack([crowd, lone]))
    sg.n_obs[:10] = np.arange(10) + 5  # group 9 most observed, then 8, ...
    sg.global_id[2] = 17  # linked to the map: first in its cell despite few observations
    sg.new_key(np.zeros((H, W), np.uint8), 10)
    assert sorted(np.flatnonzero(sg.tracked).tolist()) == [2, 8, 9, *range(10, 17)]


def test_a_capped_lk_set_still_gives_the_true_pose(clean_flight) -> None:  # type: ignore[no-untyped-def]
    """With 25 tracked groups and exact telemetry, poses stay within 0.15 m median."""
    fl = clean_flight
    params = AlignParams(scale=1.0, track_max_groups=25, track_cap_min_interval=1)
    a = FastAligner(fl.intr, params)
    out = [a.push(k, float(fl.t[k]), fl.images[k], fl.fixes[k]) for k in range(60)]
    e = frame_errors_m(fl.intr, np.stack([o.H_img_to_world for o in out]), fl.truth[:60])
    assert float(np.median(e)) < 0.15
    assert sum(o.n_inliers > 0 for o in out) > 0.9 * len(out)
    assert a.stable.n_tracked <= 25 < len(a.stable)


def test_every_group_is_tracked_when_key_frames_are_close(clean_flight) -> None:  # type: ignore[no-untyped-def]
    """Cap 25: after a 16-frame key interval 25 are tracked, after a 4-frame one all are."""
    fl = clean_flight
    a = FastAligner(fl.intr, AlignParams(scale=1.0, track_max_groups=25))
    keys, state = [], {}
    for k in range(27):
        n = a.n_key_frames
        a.push(k, float(fl.t[k]), fl.images[k], fl.fixes[k])
        if a.n_key_frames > n:
            keys.append(k)
            state[k] = (a.stable.n_tracked, len(a.stable))
    assert keys == [0, 16, 22, 26]
    assert state[16][0] == 25 < state[16][1]
    assert state[26][0] == state[26][1] > 25


def test_lk_starts_from_the_last_motion_so_fast_moves_stay_tracked() -> None:
    """Steps of 10 to 50 px (leaving a turn at 2 fps) stay within 0.1 px; LK from rest fails."""
    from skyquery.align.stable import _LK_LEVELS, _LK_WIN, _lk

    rng = np.random.default_rng(3)
    noise = rng.uniform(0, 255, (H + 40, W + 200)).astype(np.float32)
    tex = cv2.GaussianBlur(noise, (0, 0), 2.0)

    def frame(dx: float) -> np.ndarray:
        """The texture with its content moved right by ``dx`` px."""
        M = np.array([[1.0, 0.0, dx - 200.0], [0.0, 1.0, -20.0]])
        img = cv2.warpAffine(tex, M, (W, H), flags=cv2.INTER_LINEAR)
        return np.clip(img * 1.6 - 80.0, 0, 255).astype(np.uint8)

    x0 = np.column_stack([np.linspace(20, 120, 12), np.linspace(40, 140, 12)])
    sg = _groups(x0)
    offsets = np.cumsum([0.0, 10.0, 20.0, 30.0, 40.0, 50.0])
    frames = [frame(d) for d in offsets]
    for k in range(1, len(frames)):
        sg.track(frames[k - 1], frames[k])
    assert len(sg) == 12
    np.testing.assert_allclose(sg.xy, x0 + [offsets[-1], 0.0], atol=0.1)
    prev_xy = (x0 + [offsets[-2], 0.0]).astype(np.float32)
    p1, ok = _lk(frames[-2], frames[-1], prev_xy, None, _LK_WIN, _LK_LEVELS)
    err = np.hypot(*(p1 - (x0 + [offsets[-1], 0.0])).T)
    assert np.mean(~ok | (err > 1.0)) > 0.5


def test_one_frames_observations_add_the_same_with_the_unique_fast_path() -> None:
    """unique=True equals np.add.at; a centre-pixel ray adds diag(1, 1, 0) and (x, y, 0)."""
    from skyquery.align.pose import accumulate

    rng = np.random.default_rng(2)
    g = np.array([4, 1, 7])
    xn, yn = rng.normal(0, 0.3, 3), rng.normal(0, 0.3, 3)
    a = (np.zeros((9, 3, 3)), np.zeros((9, 3)))
    b = (np.zeros((9, 3, 3)), np.zeros((9, 3)))
    accumulate(*a, g, xn, yn, np.full(3, 2.0), np.full(3, -1.0), np.full(3, 60.0), np.full(3, 0.4))
    accumulate(*b, g, xn, yn, 2.0, -1.0, 60.0, 0.4, unique=True)
    np.testing.assert_allclose(a[0], b[0], atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], atol=1e-12)
    c = (np.zeros((1, 3, 3)), np.zeros((1, 3)))
    accumulate(*c, np.array([0]), np.zeros(1), np.zeros(1), 5.0, 7.0, 60.0, 1.0, unique=True)
    np.testing.assert_allclose(c[0][0], np.diag([1.0, 1.0, 0.0]))
    np.testing.assert_allclose(c[1][0], [5.0, 7.0, 0.0])
