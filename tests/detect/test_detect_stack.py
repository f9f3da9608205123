"""Stacks: earlier frames warped into the current one through the poses; long-term memory."""

from __future__ import annotations

import cv2
import numpy as np

from skyquery.detect.stack import FrameStacker, LongTermMemory, StackParams, apply_h, refine_warp


def _frames(n: int, shift_px: int, m_per_px: float = 0.1):  # type: ignore[no-untyped-def]
    """Frames sliding east over a random texture by ``shift_px`` per frame (0.1 s apart)."""
    rng = np.random.default_rng(0)
    world = rng.integers(0, 255, (64, 64 + n * shift_px, 3), dtype=np.uint8)
    for i in range(n):
        img = world[:, i * shift_px : i * shift_px + 64].copy()
        # Pixel (u, v) of frame i is ground point ((u + i * shift) * m, -v * m).
        H = np.array([[m_per_px, 0, i * shift_px * m_per_px], [0, -m_per_px, 0], [0, 0, 1.0]])
        yield i, 0.1 * i, img, H


def test_recent_frame_is_warped_onto_the_current_one() -> None:
    """Over a static scene the warped I_{j-dt} equals I_j where it overlaps, I_j elsewhere."""
    st = FrameStacker(StackParams(m_per_px=0.1, dt_s=0.2, long_gap_s=5.0))
    out = [st.push(*f) for f in _frames(5, 4)]
    s = out[4]
    assert s is not None and s.image.shape == (64, 64, 9)
    cur, recent = s.image[..., :3].astype(int), s.image[..., 3:6].astype(int)
    # dt = 0.2 s: frame 2, 8 px to the west, so it covers all but the last 8 columns.
    assert np.abs(cur[:, :54] - recent[:, :54]).max() <= 1
    assert np.array_equal(cur[:, 57:], recent[:, 57:])


def test_change_shows_where_an_object_moved() -> None:
    """An object present only in I_j differs from the warped I_{j-dt} exactly where it is."""
    frames = list(_frames(4, 4))
    fi, t, img, H = frames[3]
    img = img.copy()
    img[20:26, 30:36] = 255
    frames[3] = (fi, t, img, H)
    st = FrameStacker(StackParams(m_per_px=0.1, dt_s=0.2, long_gap_s=5.0))
    s = [st.push(*f) for f in frames][-1]
    assert s is not None
    diff = np.abs(s.image[..., :3].astype(int) - s.image[..., 3:6].astype(int)).max(axis=2)
    ys, xs = np.nonzero(diff[:, :50] > 2)
    assert (ys.min(), ys.max(), xs.min(), xs.max()) == (20, 25, 30, 35)


def test_scale_follows_the_ground_resolution() -> None:
    """Frames at 0.05 m/px are halved for a 0.1 m/px model (sizes to multiples of 4)."""
    st = FrameStacker(StackParams(m_per_px=0.1))
    img = np.zeros((100, 200, 3), np.uint8)
    s = st.push(0, 0.0, img, np.diag([0.05, -0.05, 1.0]))
    assert s is not None and s.image.shape == (52, 100, 9)
    assert st.push(1, 0.1, img, np.full((3, 3), np.nan)) is None


def test_long_term_memory_keeps_the_earliest_frame_per_cell() -> None:
    """The first frame over a cell is kept; a later one over it is not; the oldest is used."""
    mem = LongTermMemory(cell_m=10.0, max_frames=2)
    img = np.zeros((8, 8, 3), np.uint8)
    H = np.diag([0.1, 0.1, 1.0])  # centre at (0.4, 0.4): cell (0, 0)
    mem.add(0.0, img, H)
    mem.add(30.0, img + 1, H)
    assert len(mem) == 1
    kept = mem.pick(40.0, np.array([0.4, 0.4]), min_age_s=0.4, long_gap_s=20.0)
    assert kept is not None and kept.t == 0.0
    assert mem.pick(0.2, np.array([0.4, 0.4]), min_age_s=0.4, long_gap_s=20.0) is None
    for k in (1, 2):
        mem.add(50.0 + k, img, np.array([[0.1, 0, 15.0 * k], [0, 0.1, 0], [0, 0, 1]]))
    assert len(mem) == 2  # bounded: the least recently used cell went


def test_refine_warp_recovers_a_known_rotation_and_shift() -> None:
    """A frame off by 1.5 degrees, 2 % scale and (6, -4) px from what its pose says is
    put back: the refined map is the true one within 0.5 px at every corner."""
    rng = np.random.default_rng(1)
    fine = cv2.GaussianBlur(rng.integers(0, 255, (440, 680, 3)).astype(np.uint8), (0, 0), 2.0)
    coarse = cv2.resize(cv2.resize(fine, (85, 55)), (680, 440), interpolation=cv2.INTER_CUBIC)
    tex = cv2.addWeighted(fine, 0.5, coarse, 0.5, 0.0)  # texture at several scales
    cur = tex[20:420, 20:660].copy()
    # kept pixel p is cur pixel true_M p; the poses say identity.
    true_M = np.vstack([cv2.getRotationMatrix2D((320.0, 200.0), 1.5, 1.02), [0, 0, 1]])
    true_M[:2, 2] += [6.0, -4.0]
    kept = cv2.warpPerspective(cur, np.linalg.inv(true_M), (640, 400), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REFLECT)  # fmt: skip
    M = refine_warp(cur, kept, np.eye(3))
    corners = np.array([[60.0, 60.0], [580.0, 60.0], [60.0, 340.0], [580.0, 340.0]])
    got = apply_h(M, corners)
    want = apply_h(true_M, corners)
    assert np.abs(got - want).max() < 0.5
    assert np.abs(apply_h(np.eye(3), corners) - want).max() > 5.0  # the poses alone: off


def test_a_memory_handed_in_is_filled_and_used() -> None:
    """An empty memory given to a stacker is the one it fills (an earlier flight's frames
    then serve a later flight as I_k)."""
    mem = LongTermMemory(cell_m=10.0, max_frames=50)
    st = FrameStacker(StackParams(m_per_px=0.1, dt_s=0.2, long_gap_s=5.0), mem)
    for f in _frames(5, 4):
        st.push(*f)
    assert st.memory is mem and len(mem) == 1
    later = FrameStacker(StackParams(m_per_px=0.1, dt_s=0.2, long_gap_s=5.0), mem)
    fi, _, img, H = next(iter(_frames(5, 4)))
    s = later.push(fi, 3600.0, img, H)
    assert s is not None
    # I_k is the earlier flight's frame 0 over the same ground: equal to I_j here.
    assert np.abs(s.image[..., 6:9].astype(int) - s.image[..., :3].astype(int)).max() <= 1
    assert mem.pick(3600.0, np.array([3.2, -3.2]), 0.2, 5.0) is not None


def _textured_frames(n: int, pose_error_px: float):  # type: ignore[no-untyped-def]
    """Frames 0.1 s apart sliding 6 px east over a multi-scale texture at 0.1 m/px; from
    frame 1 on, the pose says the frame is ``pose_error_px`` further east than it is."""
    rng = np.random.default_rng(5)
    noise = rng.integers(0, 255, (300, 420 + 6 * n, 3)).astype(np.float32)
    world = cv2.GaussianBlur(noise, (0, 0), 5.0)  # blobs of about 15 px
    world = cv2.normalize(world, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    for i in range(n):
        img = world[:, 6 * i : 6 * i + 420].copy()
        east = 6 * i + (pose_error_px if i else 0.0)
        H = np.array([[0.1, 0, east * 0.1], [0, -0.1, 0], [0, 0, 1.0]])
        yield i, 0.1 * i, img, H


def test_misalignment_measures_a_known_pose_error() -> None:
    """Right poses leave nothing to register; poses 4 px off leave 4 px (within 0.5 px),
    which refinement removes."""
    from skyquery.detect.diagnose import misalignment_px

    def last(err: float, refine: bool) -> tuple[float, float]:
        p = StackParams(m_per_px=0.1, dt_s=0.2, long_gap_s=0.3, refine=refine)
        st = FrameStacker(p)
        s = [st.push(*f) for f in _textured_frames(5, err)][-1]
        assert s is not None
        return misalignment_px(s)

    ok = last(0.0, refine=False)
    assert max(ok) < 0.5
    # Frame 4 (pose 4 px off) against frame 2 (off too: no relative error) and frame 0
    # (right): I_k, frame 0, is 4 px off.
    off = last(4.0, refine=False)
    assert off[0] < 0.5
    assert abs(off[1] - 4.0) < 0.5
    assert max(last(4.0, refine=True)) < 0.5


def test_stack_sheet_draws_the_frames_and_their_difference(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """One row per centre far enough from the border: I_j, I_{j-dt}, I_k, and 128 plus
    I_{j-dt} - I_j; a centre at the border is left out."""
    from skyquery.detect.diagnose import stack_sheet

    img = np.zeros((60, 80, 9), np.uint8)
    img[..., 0:3], img[..., 3:6], img[..., 6:9] = 100, 110, 90
    p = stack_sheet([(img, np.array([[40.0, 30.0], [2.0, 2.0]]))], tmp_path / "s.png", 10, 2)
    sheet = cv2.imread(str(p))
    assert sheet.shape == (40, 160, 3)
    assert [int(sheet[20, 40 * k + 20, 0]) for k in range(4)] == [100, 110, 90, 138]
