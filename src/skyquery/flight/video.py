"""Frame sources: a video file (PyAV) or a folder of images, sampled at a chosen rate.

Both sources yield :class:`Frame` tuples ``(frame_idx, t_s, image)`` where
``frame_idx`` is the index in the *original* stream (so a 5 fps sample of a
30 fps video yields indices 0, 6, 12, ...), ``t_s`` is seconds since the first
frame, and ``image`` is an ``H x W x 3`` uint8 array in OpenCV's BGR order, or with
``gray=True`` an ``H x W`` uint8 luma image: what the aligners use. A video's luma is
its decoded Y plane, stretched from the limited (16-235) to the full range, so it equals
OpenCV's BGR-to-gray of the BGR frame to a DN or two at a fraction of the cost: no
colour conversion of the whole frame, neither in the decoder nor after it.

A missing, unreadable or corrupt input raises :class:`~skyquery.errors.VideoError`
with one line naming the file; a video that breaks part-way raises it naming the
last good frame, so a caller can keep what it already processed.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from fractions import Fraction
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple, Protocol

import av
import numpy as np
import numpy.typing as npt

from skyquery.errors import VideoError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff", ".bmp")

#: Pixel formats whose first plane is 8-bit luma; the ``yuvj`` ones are full range.
_YUV8 = frozenset({"yuv420p", "yuv422p", "yuv444p", "nv12", "nv21", "yuv411p", "yuv410p"})
_YUVJ8 = frozenset({"yuvj420p", "yuvj422p", "yuvj444p", "yuvj411p"})
#: PyAV's ``color_range`` of full-range (JPEG) video.
_RANGE_FULL = 2
#: Limited-range luma (16-235) to full range (0-255), rounded and clipped.
_LIMITED_TO_FULL = np.clip(np.round((np.arange(256) - 16.0) * 255.0 / 219.0), 0, 255).astype(
    np.uint8
)


def luma(frame: Any) -> npt.NDArray[np.uint8]:
    """A decoded PyAV frame's luma as full-range 8-bit gray (H, W).

    The Y plane itself for 8-bit YUV formats (stretched from the limited range unless the
    video says it is full range); other formats go through FFmpeg's conversion.
    """
    name = frame.format.name
    if name not in _YUV8 and name not in _YUVJ8:
        return np.asarray(frame.to_ndarray(format="gray"), dtype=np.uint8)
    p = frame.planes[0]
    y = np.frombuffer(p, np.uint8).reshape(p.height, p.line_size)[:, : p.width]
    if name in _YUVJ8 or getattr(frame, "color_range", 0) == _RANGE_FULL:
        return np.ascontiguousarray(y)
    import cv2  # local: OpenCV's table lookup is over 10x numpy's indexing on a frame

    return np.asarray(cv2.LUT(y, _LIMITED_TO_FULL), dtype=np.uint8)


class Frame(NamedTuple):
    """One decoded frame."""

    frame_idx: int
    t_s: float
    image: npt.NDArray[np.uint8]


@dataclass(frozen=True)
class VideoInfo:
    """What a frame source holds, read without decoding the frames."""

    path: str
    fps: float
    frame_count: int
    duration_s: float
    width_px: int
    height_px: int


class FrameSource(Protocol):
    """What every frame source offers."""

    @property
    def info(self) -> VideoInfo: ...

    def iter_frames(
        self,
        sample_fps: float | None = None,
        start_s: float = 0.0,
        end_s: float | None = None,
        gray: bool = False,
    ) -> Iterator[Frame]: ...

    def read(self, frame_idx: int) -> Frame: ...

    def close(self) -> None: ...


def sample_mask(
    frame_idx: npt.ArrayLike, fps: float, sample_fps: float | None
) -> npt.NDArray[np.bool_]:
    """Which of the given frame indices a ``sample_fps`` sampling keeps.

    A frame is kept when it is the first at or after a sample instant
    ``k / sample_fps``; with 30 fps input and 5 fps sampling every 6th frame is kept.
    """
    idx = np.asarray(frame_idx, dtype=np.int64)
    if sample_fps is None or sample_fps >= fps:
        return np.ones(idx.shape, dtype=bool)
    # Sample k is taken by the first frame i with i / fps >= k / sample_fps.
    k = np.floor(idx * sample_fps / fps + 1e-9).astype(np.int64)
    first_for_k = np.ceil(k * fps / sample_fps - 1e-9).astype(np.int64)
    return np.asarray(first_for_k == idx, dtype=bool)


def _check_sample_fps(sample_fps: float | None) -> None:
    if sample_fps is not None and not (math.isfinite(sample_fps) and sample_fps > 0):
        raise VideoError(
            f"sample_fps must be a positive number of frames per second, got {sample_fps!r}"
        )


class VideoSource:
    """Decode a video file with PyAV.

    Examples
    --------
    >>> with VideoSource("flight/video.mp4") as src:          # doctest: +SKIP
    ...     for f in src.iter_frames(sample_fps=5):
    ...         print(f.frame_idx, f.t_s, f.image.shape)
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise VideoError(f"expected a video file at {self.path}, got a missing path")
        try:
            self._container: Any = av.open(str(self.path), "r")
        except (av.FFmpegError, UnicodeDecodeError, OSError) as e:
            raise VideoError(
                f"expected a video file that PyAV/FFmpeg can decode at {self.path}, got: {_msg(e)}"
            ) from e
        if not self._container.streams.video:
            self._container.close()
            raise VideoError(f"{self.path} has no video stream")
        self._stream = self._container.streams.video[0]
        self._stream.thread_type = "AUTO"
        self._info = self._probe()

    def _probe(self) -> VideoInfo:
        s = self._stream
        rate = s.average_rate or s.guessed_rate or s.base_rate
        fps = float(rate) if rate else 0.0
        if not fps > 0:
            raise VideoError(f"video {self.path} has no frame rate")
        tb = s.time_base or Fraction(1, 1)
        if s.duration is not None:
            duration_s = float(s.duration * tb)
        elif self._container.duration is not None:
            duration_s = float(self._container.duration) / 1_000_000.0
        else:
            duration_s = 0.0
        frames = int(s.frames or 0)
        if frames <= 0:
            frames = round(duration_s * fps)
        if frames <= 0:
            raise VideoError(f"video {self.path} holds no frames")
        width, height = int(s.codec_context.width), int(s.codec_context.height)
        if width <= 0 or height <= 0:
            raise VideoError(f"video {self.path} has no frame size")
        return VideoInfo(str(self.path), fps, frames, frames / fps, width, height)

    @property
    def info(self) -> VideoInfo:
        return self._info

    def __enter__(self) -> VideoSource:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        self._container.close()

    def _index_of(self, frame: Any, counter: int) -> int:
        if frame.pts is None or self._stream.time_base is None:
            return counter
        start = self._stream.start_time or 0
        return round(float((frame.pts - start) * self._stream.time_base) * self._info.fps)

    def _decode(self, seek_to_idx: int = 0) -> Iterator[tuple[int, Any]]:
        tb = self._stream.time_base
        start = self._stream.start_time or 0
        target_pts = start + int(seek_to_idx / self._info.fps / float(tb)) if tb else 0
        # Seek to the key frame at or before the target, then decode forward.
        self._container.seek(target_pts, stream=self._stream, backward=True, any_frame=False)
        counter = 0
        last_good = -1
        try:
            for frame in self._container.decode(self._stream):
                idx = self._index_of(frame, counter)
                counter = idx + 1
                last_good = idx
                yield idx, frame
        except av.FFmpegError as e:
            if last_good < 0:
                raise VideoError(
                    f"expected a video file that PyAV/FFmpeg can decode at {self.path}, "
                    f"got: {_msg(e)}"
                ) from e
            raise VideoError(
                f"video {self.path} is corrupt after frame {last_good} ({_msg(e)})"
            ) from e

    def iter_frames(
        self,
        sample_fps: float | None = None,
        start_s: float = 0.0,
        end_s: float | None = None,
        gray: bool = False,
    ) -> Iterator[Frame]:
        """Decode frames in order, keeping a ``sample_fps`` sampling within ``[start_s, end_s)``.

        ``gray``: yield luma images (:func:`luma`) instead of BGR.
        """
        _check_sample_fps(sample_fps)
        fps = self._info.fps
        first_idx = max(0, math.ceil(start_s * fps - 1e-9))
        last_idx = math.inf if end_s is None else math.ceil(end_s * fps - 1e-9)
        for idx, frame in self._decode(seek_to_idx=first_idx):
            if idx < first_idx:
                continue
            if idx >= last_idx:
                break
            if sample_fps is not None and not sample_mask([idx], fps, sample_fps)[0]:
                continue
            yield Frame(idx, idx / fps, luma(frame) if gray else frame.to_ndarray(format="bgr24"))

    def read(self, frame_idx: int) -> Frame:
        """Seek to one frame and decode it."""
        if not 0 <= frame_idx < self._info.frame_count:
            raise VideoError(
                f"frame index must be in [0, {self._info.frame_count}) for {self.path}, "
                f"got {frame_idx}"
            )
        for f in self.iter_frames(start_s=frame_idx / self._info.fps):
            return f
        raise VideoError(f"video {self.path} ends before frame {frame_idx}")


class ImageFolderSource:
    """A folder of images (``frames/000000.jpg`` ...) played at ``fps``."""

    def __init__(self, path: str | Path, fps: float) -> None:
        self.path = Path(path)
        if not self.path.is_dir():
            raise VideoError(f"image folder {self.path} does not exist")
        if not (math.isfinite(fps) and fps > 0):
            raise VideoError(f"an image folder needs fps > 0, got {fps!r} for {self.path}")
        self.files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise VideoError(
                f"image folder {self.path} holds no images (expected {', '.join(IMAGE_SUFFIXES)})"
            )
        first = self._load(0)
        h, w = first.shape[:2]
        n = len(self.files)
        self._info = VideoInfo(str(self.path), float(fps), n, n / fps, int(w), int(h))

    @property
    def info(self) -> VideoInfo:
        return self._info

    def __enter__(self) -> ImageFolderSource:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Nothing to release; here for the FrameSource protocol."""

    def _load(self, i: int, gray: bool = False) -> npt.NDArray[np.uint8]:
        import cv2  # local: OpenCV only decodes the images here

        img = cv2.imread(str(self.files[i]), cv2.IMREAD_GRAYSCALE if gray else cv2.IMREAD_COLOR)
        if img is None:
            raise VideoError(f"image {self.files[i]} is not a readable image")
        return np.asarray(img, dtype=np.uint8)

    def iter_frames(
        self,
        sample_fps: float | None = None,
        start_s: float = 0.0,
        end_s: float | None = None,
        gray: bool = False,
    ) -> Iterator[Frame]:
        """Load images in order, keeping a ``sample_fps`` sampling within ``[start_s, end_s)``.

        ``gray``: yield grayscale images (OpenCV's conversion) instead of BGR.
        """
        _check_sample_fps(sample_fps)
        fps = self._info.fps
        idx = np.arange(len(self.files))
        t = idx / fps
        keep = sample_mask(idx, fps, sample_fps) & (t >= start_s - 1e-9)
        if end_s is not None:
            keep &= t < end_s - 1e-9
        for i in idx[keep]:
            yield Frame(int(i), float(i) / fps, self._load(int(i), gray))

    def read(self, frame_idx: int) -> Frame:
        """Load one image by index."""
        if not 0 <= frame_idx < len(self.files):
            raise VideoError(
                f"frame index must be in [0, {len(self.files)}) for {self.path}, got {frame_idx}"
            )
        return Frame(frame_idx, frame_idx / self._info.fps, self._load(frame_idx))


def open_frames(path: str | Path, fps: float | None = None) -> VideoSource | ImageFolderSource:
    """Open a video file, or an image folder (which needs ``fps``)."""
    p = Path(path)
    if p.is_dir():
        if fps is None:
            raise VideoError(f"image folder {p} needs a frame rate (fps), got none")
        return ImageFolderSource(p, fps)
    return VideoSource(p)


def probe_video(path: str | Path, fps: float | None = None) -> VideoInfo:
    """Read a video's (or image folder's) frame rate, size and length, and close it.

    The first frame is decoded too, so a file with a valid header but a
    corrupt stream fails here rather than half-way through processing.
    """
    with open_frames(path, fps) as src:
        for _ in src.iter_frames(end_s=1.0 / src.info.fps):
            break
        else:
            raise VideoError(
                f"expected a video file that PyAV/FFmpeg can decode at {path}, "
                "got: no decodable frame"
            )
        return src.info


def creation_time_s(path: str | Path) -> float | None:
    """The video's creation time from its container metadata, in Unix seconds, or None.

    MP4 and MOV files carry ``creation_time`` (ISO 8601, UTC) in the container
    or in the video stream; a file without one, or one PyAV cannot open, gives
    None. Nothing is decoded.

    Examples
    --------
    >>> creation_time_s("DJI_0001.MP4")  # doctest: +SKIP
    1684679415.0
    """
    p = Path(path)
    if not p.is_file():
        return None
    try:
        with av.open(str(p), "r") as c:
            tags = [dict(c.metadata)] + [dict(s.metadata) for s in c.streams.video]
    except (av.FFmpegError, UnicodeDecodeError, OSError):
        return None
    for t in tags:
        text = str(t.get("creation_time", "")).strip()
        if not text:
            continue
        try:
            when = datetime.fromisoformat(text)
        except ValueError:
            continue
        if when.tzinfo is None:  # FFmpeg writes UTC; a bare time means UTC too
            when = when.replace(tzinfo=UTC)
        return when.timestamp()
    return None


def _msg(e: BaseException) -> str:
    # PyAV's errors read "[Errno 1094995529] Invalid data ...: 'path'"; the reason
    # alone (strerror) is what a user can act on.
    reason = getattr(e, "strerror", None)
    if isinstance(e, av.FFmpegError) and reason:
        return str(reason)
    s = str(e).strip().splitlines()
    return s[0] if s else type(e).__name__
