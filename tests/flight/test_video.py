"""Tests for frame sources: PyAV video sampling and seeking, image folders, bad input."""

from __future__ import annotations

from pathlib import Path

import av
import cv2
import numpy as np
import pytest

from skyquery.errors import VideoError
from skyquery.flight.video import (
    ImageFolderSource,
    VideoSource,
    creation_time_s,
    open_frames,
    probe_video,
    sample_mask,
)

W, H, FPS, N = 64, 48, 30, 60


def _frame_image(i: int) -> np.ndarray:
    """Frame i encodes its own index as a bright bar at column 2*i % W."""
    img = np.full((H, W, 3), 40, np.uint8)
    img[:, (2 * i) % W : (2 * i) % W + 2] = 230
    return img


def _bar_column(img: np.ndarray) -> int:
    return int(np.flatnonzero(img[:, :, 1].mean(axis=0) > 135)[0])


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2 s, 30 fps H.264 video whose frame i shows a bar at column 2i."""
    path = tmp_path_factory.mktemp("video") / "video.mp4"
    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=FPS)
        s.width, s.height, s.pix_fmt = W, H, "yuv420p"
        s.options = {"g": "10", "crf": "10"}
        for i in range(N):
            for pkt in s.encode(av.VideoFrame.from_ndarray(_frame_image(i), format="bgr24")):
                c.mux(pkt)
        for pkt in s.encode():
            c.mux(pkt)
    return path


def test_probe(video: Path) -> None:
    """probe_video reads fps, frame count, duration and size of the real file."""
    info = probe_video(video)
    assert (info.fps, info.frame_count, info.width_px, info.height_px) == (30.0, 60, 64, 48)
    assert info.duration_s == pytest.approx(2.0)


def test_sample_5_of_30_fps(video: Path) -> None:
    """Sampling 5 fps from 30 fps keeps every 6th frame, with its true content and time."""
    with VideoSource(video) as src:
        frames = list(src.iter_frames(sample_fps=5))
    assert [f.frame_idx for f in frames] == list(range(0, 60, 6))
    assert [f.t_s for f in frames] == pytest.approx([i / 30 for i in range(0, 60, 6)])
    assert [_bar_column(f.image) for f in frames] == [(2 * i) % W for i in range(0, 60, 6)]
    assert frames[0].image.shape == (H, W, 3) and frames[0].image.dtype == np.uint8


def test_gray_frames_are_the_luma_of_the_bgr_ones(video: Path) -> None:
    """gray=True yields the stretched Y plane: BGR-to-gray of the BGR frame to 2 DN."""
    with VideoSource(video) as src:
        bgr = list(src.iter_frames(sample_fps=5))
    with VideoSource(video) as src:
        gray = list(src.iter_frames(sample_fps=5, gray=True))
    assert [f.frame_idx for f in gray] == [f.frame_idx for f in bgr]
    for g, b in zip(gray, bgr, strict=True):
        assert g.image.shape == (H, W) and g.image.dtype == np.uint8
        ref = cv2.cvtColor(b.image, cv2.COLOR_BGR2GRAY).astype(int)
        assert np.abs(g.image.astype(int) - ref).max() <= 2
    # Full range, not the limited 16-235: the bar is bright, the ground dark, as encoded.
    assert abs(int(np.median(gray[0].image)) - 40) <= 2
    assert [int(np.flatnonzero(f.image.mean(axis=0) > 135)[0]) for f in gray] == [
        (2 * i) % W for i in range(0, 60, 6)
    ]


def test_gray_frames_of_an_image_folder(tmp_path: Path) -> None:
    """An image folder's gray frames are OpenCV's grayscale reading of its images."""
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"{i:06d}.png"), _frame_image(i))
    with ImageFolderSource(tmp_path, fps=5) as src:
        g = [f.image for f in src.iter_frames(gray=True)]
    assert [im.shape for im in g] == [(H, W)] * 3
    np.testing.assert_array_equal(g[1], cv2.cvtColor(_frame_image(1), cv2.COLOR_BGR2GRAY))


def test_seek_reads_the_right_frame(video: Path) -> None:
    """read(k) seeks and decodes frame k, also between key frames and backwards."""
    with VideoSource(video) as src:
        for k in (37, 5, 59, 0, 21):
            f = src.read(k)
            assert f.frame_idx == k
            assert _bar_column(f.image) == (2 * k) % W


def test_time_window(video: Path) -> None:
    """iter_frames(start_s, end_s) yields exactly the frames in [start, end)."""
    with VideoSource(video) as src:
        idx = [f.frame_idx for f in src.iter_frames(start_s=1.5, end_s=1.7)]
    assert idx == [45, 46, 47, 48, 49, 50]


@pytest.mark.parametrize(
    ("fps", "sample", "expected"),
    [
        (30.0, 5.0, [0, 6, 12, 18]),
        (30.0, 30.0, list(range(20))),
        (25.0, 10.0, [0, 3, 5, 8, 10, 13, 15, 18]),  # sample instants 0, .1, .2 ... s
        (30.0, None, list(range(20))),
    ],
)
def test_sample_mask(fps: float, sample: float | None, expected: list[int]) -> None:
    """The sampler keeps the first frame at or after each sample instant."""
    idx = np.arange(20)
    assert idx[sample_mask(idx, fps, sample)].tolist() == expected


def test_missing_video(tmp_path: Path) -> None:
    """A missing file gives one line naming it."""
    with pytest.raises(VideoError, match=r"expected a video file at .*nope.mp4, got a missing"):
        probe_video(tmp_path / "nope.mp4")


def test_garbage_video(tmp_path: Path) -> None:
    """Random bytes named .mp4 name the file and FFmpeg's reason, not PyAV's errno."""
    p = tmp_path / "video.mp4"
    p.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    with pytest.raises(VideoError) as e:
        probe_video(p)
    assert str(e.value) == (
        f"expected a video file that PyAV/FFmpeg can decode at {p}, "
        "got: Invalid data found when processing input"
    )


def test_truncated_video_keeps_good_frames(video: Path, tmp_path: Path) -> None:
    """A video cut short yields its good frames, then stops or names the last good frame."""
    data = video.read_bytes()
    p = tmp_path / "cut.mp4"
    p.write_bytes(data[: len(data) // 2])
    got: list[int] = []
    try:
        with open_frames(p) as src:
            got.extend(f.frame_idx for f in src.iter_frames())
    except VideoError as e:
        assert "cut.mp4" in str(e)
    assert got == list(range(len(got)))
    assert len(got) < N


def test_bad_sample_rate(video: Path) -> None:
    """A non-positive sample rate is rejected before decoding."""
    with (
        VideoSource(video) as src,
        pytest.raises(VideoError, match="sample_fps must be a positive"),
    ):
        next(src.iter_frames(sample_fps=0))


def test_image_folder(tmp_path: Path) -> None:
    """An image folder plays at the given fps, sorted by name, with sampling."""
    d = tmp_path / "frames"
    d.mkdir()
    for i in range(12):
        cv2.imwrite(str(d / f"{i:06d}.png"), _frame_image(i))
    src = open_frames(d, fps=6.0)
    assert isinstance(src, ImageFolderSource)
    assert (src.info.frame_count, src.info.duration_s, src.info.width_px) == (12, 2.0, W)
    frames = list(src.iter_frames(sample_fps=2.0))
    assert [f.frame_idx for f in frames] == [0, 3, 6, 9]
    assert [_bar_column(f.image) for f in frames] == [0, 6, 12, 18]
    assert src.read(7).t_s == pytest.approx(7 / 6)


@pytest.mark.parametrize(
    ("setup", "match"),
    [
        ("empty", r"holds no images"),
        ("no_fps", r"needs a frame rate"),
        ("bad_image", r"image .*000000.jpg is not a readable image"),
    ],
)
def test_image_folder_errors(tmp_path: Path, setup: str, match: str) -> None:
    """Image-folder faults name the folder or file and what was wrong."""
    d = tmp_path / "frames"
    d.mkdir()
    if setup == "bad_image":
        (d / "000000.jpg").write_bytes(b"not a jpeg")
    if setup == "no_fps":
        cv2.imwrite(str(d / "000000.png"), _frame_image(0))
    with pytest.raises(VideoError, match=match):
        open_frames(d, fps=None if setup == "no_fps" else 5.0)


def _video_with_metadata(path: Path, metadata: dict[str, str]) -> Path:
    with av.open(str(path), "w") as c:
        c.metadata.update(metadata)
        s = c.add_stream("libx264", rate=10)
        s.width, s.height, s.pix_fmt = W, H, "yuv420p"
        for pkt in s.encode(av.VideoFrame.from_ndarray(_frame_image(0), format="bgr24")):
            c.mux(pkt)
        for pkt in s.encode():
            c.mux(pkt)
    return path


def test_creation_time_from_container_metadata(tmp_path: Path) -> None:
    """creation_time 2023-05-21T14:30:15Z is Unix 1684679415; none or garbage gives None."""
    p = _video_with_metadata(tmp_path / "a.mp4", {"creation_time": "2023-05-21T14:30:15.000000Z"})
    assert creation_time_s(p) == 1684679415.0
    assert creation_time_s(_video_with_metadata(tmp_path / "b.mp4", {})) is None
    (tmp_path / "c.mp4").write_bytes(b"not a video")
    assert creation_time_s(tmp_path / "c.mp4") is None
    assert creation_time_s(tmp_path / "missing.mp4") is None
