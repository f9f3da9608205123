"""Inference: a model directory's detector over stacks, a flight, or one picture.

A detector is a :class:`ModelInfo` plus a backend that turns a batch of stacks into
objectness maps (one score per cell). Centres are the peaks of the map: a cell that is the
maximum of its neighbourhood (``nms_cells``, about the object's size, so two peaks are never
closer than one object) and above ``min_score``, refined to sub-cell position by the mean of
the 3 x 3 scores around it. Each centre becomes the class's box in metres: a rectangle in
the frame's pixels mapped to a world polygon through the frame's pose.

Our network runs by default through ONNX Runtime (:class:`OrtNetBackend`: the network with
its sigmoid exported once at load time, in memory), measured 2 to 4 times faster than torch
on this machine's CPU for the same weights; :class:`TorchBackend` (batched under
``torch.inference_mode``, channels-last, the thread count set) is the fallback where the
export fails, and what training validates with. :func:`detect_flight` streams: frames are
decoded, stacked and detected ``batch_size`` at a time, so memory is bounded whatever the
flight's length.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
import numpy.typing as npt

from skyquery.arrays import Float32Array, FloatArray, Image
from skyquery.detect.registry import ModelInfo, read_model_info, read_weights
from skyquery.detect.stack import LongTermMemory, Stack, StackParams, apply_h, stacks
from skyquery.errors import ParamError


class Backend(Protocol):
    """What turns a batch of stacks into objectness maps."""

    def heatmaps(self, batch: Image) -> Float32Array:
        """(N, H, W, C) uint8 stacks to (N, H / cell, W / cell) scores in [0, 1]."""
        ...


class TorchBackend:
    """The network of :mod:`skyquery.detect.model`, batched, channels-last, no autograd."""

    def __init__(self, net: Any, threads: int | None = None) -> None:
        import torch

        if threads is not None:
            torch.set_num_threads(threads)
        self.net = net.eval().to(memory_format=torch.channels_last)

    def heatmaps(self, batch: Image) -> Float32Array:
        """Scores of a (N, H, W, C) uint8 batch."""
        import torch

        with torch.inference_mode():
            # NHWC bytes viewed as NCHW are already channels-last: no copy before the cast.
            x = torch.from_numpy(np.ascontiguousarray(batch)).permute(0, 3, 1, 2)
            x = x.float().div_(255.0)
            y = torch.sigmoid(self.net(x))
        return np.asarray(y[:, 0].numpy(), dtype=np.float32)


class OrtNetBackend:
    """The same network through ONNX Runtime: exported (with its sigmoid) to an in-memory
    ONNX graph with dynamic batch and frame size, run on ``threads`` intra-op threads.

    The graph takes NCHW float32: a graph taking the uint8 stacks as they are (layout and
    scaling inside) measured slower, ONNX Runtime's transpose being single-threaded.
    """

    def __init__(self, net: Any, threads: int | None = None) -> None:
        import io
        import warnings

        import onnxruntime as ort
        import torch

        class _WithSigmoid(torch.nn.Module):
            def __init__(self, inner: Any) -> None:
                super().__init__()
                self.inner = inner

            def forward(self, x: torch.Tensor) -> torch.Tensor:
                return torch.sigmoid(self.inner(x)[:, 0])

        buf = io.BytesIO()
        probe = torch.zeros(1, net.in_channels, 64, 64)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the exporter's notes on its legacy path
            torch.onnx.export(
                # The exporter writes to any binary file object; its stub says paths only.
                _WithSigmoid(net.eval()), (probe,), buf,  # type: ignore[arg-type]
                input_names=["x"], output_names=["y"],
                dynamic_axes={"x": {0: "n", 2: "h", 3: "w"}}, dynamo=False,
            )  # fmt: skip
        opts = ort.SessionOptions()
        if threads is not None:
            opts.intra_op_num_threads = threads
            opts.inter_op_num_threads = 1
        self.session = ort.InferenceSession(
            buf.getvalue(), opts, providers=["CPUExecutionProvider"]
        )

    def heatmaps(self, batch: Image) -> Float32Array:
        """Scores of a (N, H, W, C) uint8 batch."""
        x = np.ascontiguousarray(np.asarray(batch).transpose(0, 3, 1, 2), dtype=np.float32)
        x *= np.float32(1.0 / 255.0)
        return np.asarray(self.session.run(None, {"x": x})[0], dtype=np.float32)


#: Backends :func:`load_detector` can run our network on.
BACKENDS = ("auto", "onnxruntime", "torch")


@dataclass(frozen=True)
class PeakParams:
    """Peak finding.

    Parameters
    ----------
    min_score : float
        Lowest objectness kept.
    nms_cells : int or None
        Side of the neighbourhood a peak must dominate, cells (odd); None: from the
        object's size (its smaller side, at least 3 cells).
    max_peaks : int
        Most detections per frame (highest scores kept).
    """

    min_score: float = 0.05
    nms_cells: int | None = None
    max_peaks: int = 500

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_score < 1.0:
            raise ParamError(f"expected min_score in [0, 1), got {self.min_score!r}")
        if self.nms_cells is not None and (self.nms_cells < 1 or self.nms_cells % 2 == 0):
            raise ParamError(f"expected an odd nms_cells >= 1, got {self.nms_cells!r}")
        if self.max_peaks < 1:
            raise ParamError(f"expected max_peaks >= 1, got {self.max_peaks!r}")


def find_peaks(
    heat: Float32Array, cell_px: int, min_score: float, nms_cells: int, max_peaks: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Peaks of one objectness map: ``(x_px, y_px, score)``, highest score first.

    Pixel coordinates are those of the map's input (cell centres at ``(i + 0.5) * cell_px``).

    Examples
    --------
    >>> h = np.zeros((8, 8), np.float32); h[2, 5] = 0.9; h[2, 6] = 0.3
    >>> x, y, s = find_peaks(h, 4, 0.1, 3, 10)
    >>> [round(float(v), 2) for v in (x[0], y[0], s[0])]
    [22.8, 10.0, 0.9]
    """
    h = np.asarray(heat, dtype=np.float32)
    # A plateau (an object centred between cells scores two cells alike) must give one
    # peak: ties are broken by a ramp far below any score difference, in float64.
    hb = h.astype(np.float64) + np.arange(h.size, dtype=np.float64).reshape(h.shape) * 1e-13
    k = np.ones((nms_cells, nms_cells), np.uint8)
    mx = cv2.dilate(hb, k)
    ys, xs = np.nonzero((hb >= mx) & (h >= min_score) & (h > 0))
    if len(ys) == 0:
        z = np.zeros(0)
        return z, z, z
    s = h[ys, xs].astype(np.float64)
    order = np.argsort(-s, kind="stable")[:max_peaks]
    ys, xs, s = ys[order], xs[order], s[order]
    # Sub-cell position: the score-weighted mean of the 3 x 3 cells around the peak.
    pad = np.pad(h, 1)
    dx = np.zeros(len(ys))
    dy = np.zeros(len(ys))
    w = np.zeros(len(ys))
    for oy in (-1, 0, 1):
        for ox in (-1, 0, 1):
            v = pad[ys + 1 + oy, xs + 1 + ox].astype(np.float64)
            dx += v * ox
            dy += v * oy
            w += v
    dx /= w
    dy /= w
    return (xs + 0.5 + dx) * cell_px, (ys + 0.5 + dy) * cell_px, s


#: Share of the class's centre spacing a peak's suppression may reach.
NMS_REACH = 0.6


def nms_cells_for(spacing_m: float, m_per_px: float, cell_px: int) -> int:
    """The side (cells, odd, >= 3) of the neighbourhood a peak must dominate.

    A peak suppresses lower cells up to ``side // 2`` cells away (in x and y); that reach
    stays within :data:`NMS_REACH` of the class's spacing, so two objects as close as
    they ever come (parked cars side by side, about 2 m apart) give two peaks.

    Examples
    --------
    >>> nms_cells_for(2.0, 0.25, 4), nms_cells_for(2.0, 0.1, 4), nms_cells_for(0.5, 0.08, 4)
    (3, 7, 3)
    """
    cell_m = m_per_px * cell_px
    reach = max(1, math.floor(NMS_REACH * spacing_m / cell_m + 1e-9))
    return 2 * reach + 1


@dataclass
class Detector:
    """A model directory's description and its backend."""

    info: ModelInfo
    backend: Backend
    peaks: PeakParams = PeakParams()
    name: str = ""

    @property
    def stack_params(self) -> StackParams:
        """How this detector's stacks are built."""
        i = self.info
        return StackParams(
            m_per_px=i.m_per_px, cell_px=i.cell_px, dt_s=i.dt_s, long_gap_s=i.long_gap_s,
            in_channels=9 if i.in_channels == 9 or i.kind == "background" else 3,
        )  # fmt: skip

    def nms_cells(self) -> int:
        """The peak neighbourhood, cells: odd, at least 3, and no wider than
        :func:`nms_cells_for` allows for the class's spacing."""
        if self.peaks.nms_cells is not None:
            return self.peaks.nms_cells
        i = self.info
        return nms_cells_for(i.spacing_m or min(i.size_m), i.m_per_px, i.cell_px)

    def detect_batch(self, images: Image) -> list[tuple[FloatArray, FloatArray, FloatArray]]:
        """Peaks (processing pixels) of a (N, H, W, C) batch of stacks."""
        if images.shape[-1] != self.info.in_channels and self.info.kind != "background":
            images = images[..., : self.info.in_channels]
        heat = self.backend.heatmaps(images)
        n = self.nms_cells()
        p = self.peaks
        return [find_peaks(h, self.info.cell_px, p.min_score, n, p.max_peaks) for h in heat]


def load_detector(
    model_dir: str | Path,
    *,
    threads: int | None = None,
    peaks: PeakParams | None = None,
    backend: str = "auto",
) -> Detector:
    """The detector of a model directory (errors as :func:`read_model_info`).

    ``backend`` runs our network on ONNX Runtime (``"onnxruntime"``), torch (``"torch"``),
    or ONNX Runtime unless its export fails, then torch (``"auto"``). Other kinds have
    their own backend.
    """
    if backend not in BACKENDS:
        raise ParamError(f"expected a backend among {', '.join(BACKENDS)}, got {backend!r}")
    info = read_model_info(model_dir)
    runner: Backend
    if info.kind in ("change-aware", "single-frame"):
        from skyquery.detect.model import ChangeAwareNet

        net = ChangeAwareNet(info.in_channels, info.width, info.cell_px)
        sd = read_weights(model_dir)
        try:
            net.load_state_dict(sd)
        except RuntimeError as e:
            from skyquery.detect.registry import ModelDirError

            first = str(e).strip().splitlines()[0]
            raise ModelDirError(
                f"expected weights of the network model.json describes in {model_dir}, "
                f"got others ({first})"
            ) from None
        runner = net_backend(net, threads, backend)
    else:
        from skyquery.detect.baselines import backend_for

        runner = backend_for(info, Path(model_dir))
    return Detector(info, runner, peaks or PeakParams(), Path(model_dir).name)


def net_backend(net: Any, threads: int | None, backend: str = "auto") -> Backend:
    """A backend for our network: ``backend`` as :func:`load_detector` takes it."""
    if backend == "torch":
        return TorchBackend(net, threads)
    if backend == "onnxruntime":
        return OrtNetBackend(net, threads)
    try:
        return OrtNetBackend(net, threads)
    except Exception:  # the exporter or ONNX Runtime missing or failing: torch runs it
        return TorchBackend(net, threads)


#: Columns of :func:`detect_flight`'s result (the store's detections columns).
DetectionColumns = dict[str, Any]


#: Bytes of one box polygon as WKB: byte order, type, ring count, point count, 5 points.
BOX_WKB_BYTES = 1 + 4 + 4 + 4 + 5 * 16


def box_wkb(corners: FloatArray) -> npt.NDArray[np.uint8]:
    """(N, 4, 2) box corners as (N, 93) uint8 rows of little-endian WKB polygons (the ring
    closed), built in NumPy: a detection's polygon without a Python object per row (a
    shapely polygon costs about 415 bytes; this costs 93)."""
    n = len(corners)
    out = np.empty((n, BOX_WKB_BYTES), np.uint8)
    out[:, 0] = 1  # little-endian
    out[:, 1:13] = np.frombuffer(np.array([3, 1, 5], "<u4").tobytes(), np.uint8)
    ring = np.concatenate([corners, corners[:, :1]], axis=1).astype("<f8")
    out[:, 13:] = ring.reshape(n, 10).view(np.uint8).reshape(n, 80)
    return out


def _columns(
    stack: Stack, peaks: tuple[FloatArray, FloatArray, FloatArray], det: Detector
) -> DetectionColumns:
    x, y, s = peaks
    info = det.info
    n = len(x)
    sx, sy = stack.scale
    hw, hh = info.size_m[0] / info.m_per_px / 2, info.size_m[1] / info.m_per_px / 2
    corners = np.stack(
        [np.column_stack([x + ax * hw, y + ay * hh])
         for ax, ay in ((-1, -1), (1, -1), (1, 1), (-1, 1))], axis=1,
    ).reshape(n, 4, 2)  # fmt: skip
    world = apply_h(stack.H_proc_to_world, corners.reshape(-1, 2)).reshape(n, 4, 2)
    centres = apply_h(stack.H_proc_to_world, np.column_stack([x, y])).reshape(n, 2)
    b = np.column_stack([world.min(axis=1), world.max(axis=1)]) if n else np.zeros((0, 4))
    return {
        "frame_idx": np.full(n, stack.frame_idx, np.int64), "t": np.full(n, stack.t),
        "cls": np.full(n, info.cls, object), "score": s,
        "x_m": centres[:, 0], "y_m": centres[:, 1],
        "xmin_m": b[:, 0], "ymin_m": b[:, 1], "xmax_m": b[:, 2], "ymax_m": b[:, 3],
        "polygon_wkb": box_wkb(world),
        "xmin_px": (x - hw) / sx, "ymin_px": (y - hh) / sy,
        "xmax_px": (x + hw) / sx, "ymax_px": (y + hh) / sy,
        "model": np.full(n, det.name, object),
    }  # fmt: skip


def concat_columns(parts: Sequence[DetectionColumns]) -> DetectionColumns:
    """Concatenate detection columns (an empty list gives empty columns)."""
    if not parts:
        z = np.zeros(0)
        return {
            "frame_idx": np.zeros(0, np.int64), "t": z, "cls": np.zeros(0, object), "score": z,
            "x_m": z, "y_m": z, "xmin_m": z, "ymin_m": z, "xmax_m": z, "ymax_m": z,
            "polygon_wkb": np.zeros((0, BOX_WKB_BYTES), np.uint8), "xmin_px": z, "ymin_px": z,
            "xmax_px": z,
            "ymax_px": z, "model": np.zeros(0, object),
        }  # fmt: skip
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def batched(items: Iterable[Stack], size: int) -> Iterator[list[Stack]]:
    """Lists of at most ``size`` stacks."""
    buf: list[Stack] = []
    for it in items:
        buf.append(it)
        if len(buf) == size:
            yield buf
            buf = []
    if buf:
        yield buf


def iter_detect_stacks(
    det: Detector,
    items: Iterable[Stack],
    batch_size: int = 8,
    on_frame: Callable[[int], None] | None = None,
) -> Iterator[DetectionColumns]:
    """Detections of a stream of stacks, one set of columns per batch (streaming)."""
    if batch_size < 1:
        raise ParamError(f"expected batch_size >= 1, got {batch_size}")
    for batch in batched(items, batch_size):
        shapes = {b.image.shape for b in batch}
        groups = [batch] if len(shapes) == 1 else [[b] for b in batch]
        parts: list[DetectionColumns] = []
        for g in groups:
            peaks = det.detect_batch(np.stack([b.image for b in g]))
            parts.extend(_columns(b, p, det) for b, p in zip(g, peaks, strict=True))
        if on_frame is not None:
            on_frame(len(batch))
        yield concat_columns(parts)


def detect_stacks(
    det: Detector,
    items: Iterable[Stack],
    batch_size: int = 8,
    on_frame: Callable[[int], None] | None = None,
) -> DetectionColumns:
    """Detections of a stream of stacks, batch by batch, as one set of columns."""
    return concat_columns(list(iter_detect_stacks(det, items, batch_size, on_frame)))


def detect_frames(
    det: Detector,
    frames: Iterable[tuple[int, float, Image, FloatArray]],
    *,
    batch_size: int = 8,
    memory: LongTermMemory | None = None,
    on_frame: Callable[[int], None] | None = None,
) -> DetectionColumns:
    """Detections of ``(frame_idx, t, image, H_img_to_world)`` frames in flight order."""
    return detect_stacks(det, stacks(frames, det.stack_params, memory), batch_size, on_frame)


def detect_image(
    det: Detector, image: Image, m_per_px: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Single-frame detections in one picture: ``(x_px, y_px, score)`` in its own pixels,
    highest score first. The picture is rescaled to the model's resolution; a change-aware
    model sees the picture as all three frames (nothing changed)."""
    if not (math.isfinite(m_per_px) and m_per_px > 0):
        raise ParamError(f"expected --m-per-px > 0 (metres per pixel), got {m_per_px!r}")
    info = det.info
    h0, w0 = image.shape[:2]
    s = m_per_px / info.m_per_px
    from skyquery.detect.stack import processing_size, resize_to

    w, h = processing_size(w0, h0, s, info.cell_px)
    cur = resize_to(image, w, h)
    reps = info.in_channels // 3 if info.kind != "background" else 3
    batch = np.asarray(np.concatenate([cur] * reps, axis=2)[None], dtype=np.uint8)
    x, y, sc = det.detect_batch(batch)[0]
    return x * w0 / w, y * h0 / h, sc


def detect_flight(
    fd: Any,
    frames: Any,
    det: Detector,
    *,
    batch_size: int = 8,
    sample_fps: float | None = None,
    memory: LongTermMemory | None = None,
    on_frame: Callable[[int], None] | None = None,
) -> DetectionColumns:
    """Detections of a flight directory, warped and placed with an aligned frames table.

    ``frames`` is the alignment's :class:`~skyquery.align.frames_table.FramesTable` (the
    estimated poses; frames it lacks are skipped).
    """
    return concat_columns(list(iter_detect_flight(
        fd, frames, det, batch_size=batch_size, sample_fps=sample_fps, memory=memory,
        on_frame=on_frame,
    )))  # fmt: skip


def iter_detect_flight(
    fd: Any,
    frames: Any,
    det: Detector,
    *,
    batch_size: int = 8,
    sample_fps: float | None = None,
    memory: LongTermMemory | None = None,
    on_frame: Callable[[int], None] | None = None,
) -> Iterator[DetectionColumns]:
    """:func:`detect_flight` one batch at a time: memory stays bounded on any flight."""
    from skyquery.detect.data import flight_frames, homographies

    H_of = homographies(fd, frames)
    yield from iter_detect_stacks(
        det, stacks(flight_frames(fd, H_of, sample_fps), det.stack_params, memory),
        batch_size, on_frame,
    )  # fmt: skip


#: Frames per part of :func:`iter_detect_parts`: one store write of ``detect run``, one
#: spilled part of ``process``'s detection job.
PART_FRAMES = 256


def iter_detect_parts(
    fd: Any,
    frames: Any,
    det: Detector,
    *,
    batch_size: int = 8,
    sample_fps: float | None = None,
    part_frames: int = PART_FRAMES,
    on_frame: Callable[[int], None] | None = None,
) -> Iterator[DetectionColumns]:
    """:func:`iter_detect_flight` in the store's columns (:func:`store_columns`), one part
    per ``part_frames`` frames or more (whole batches; the last part may hold fewer). At
    least one part comes, empty when nothing was detected, so a writer that replaces a
    model's rows on its first part always does."""
    pending: list[DetectionColumns] = []
    frames_in = 0
    sent = False

    def count(n: int) -> None:
        nonlocal frames_in
        frames_in += n
        if on_frame is not None:
            on_frame(n)

    for part in iter_detect_flight(fd, frames, det, batch_size=batch_size,
                                   sample_fps=sample_fps, on_frame=count):  # fmt: skip
        pending.append(part)
        if frames_in >= part_frames:
            yield store_columns(concat_columns(pending))
            pending.clear()
            frames_in, sent = 0, True
    if pending or not sent:
        yield store_columns(concat_columns(pending))


#: Columns of a detection result that the store's detections table does not keep.
_NOT_STORED = ("x_m", "y_m")


def store_columns(cols: DetectionColumns) -> DetectionColumns:
    """The columns :meth:`skyquery.store.Catalog.put_detections` takes."""
    return {k: v for k, v in cols.items() if k not in _NOT_STORED}
