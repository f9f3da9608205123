"""Baselines behind the detector interface: background subtraction and your own ONNX model.

* **Single-frame** is the change-aware network trained on I_j alone (``in_channels`` 3,
  kind ``"single-frame"``): :func:`skyquery.detect.train.train` with ``single_frame=True``.
* **Classical** (kind ``"background"``): background subtraction over the aligned frames.
  The change at a pixel is the larger of the colour differences between I_j and the warped
  I_{j-dt}, and I_j and the warped long-term I_k; its mean per cell, squashed to [0, 1] by
  ``1 - exp(-change / 25 DN)``, is the objectness map. It has no weights.
* **Bring your own** (kind ``"onnx"``): an ONNX model that maps a float32 (N, C, H, W)
  batch in [0, 1] (BGR, C = 3 or 9) to per-cell probabilities (N, 1, H / cell, W / cell);
  :func:`import_onnx` makes a model directory of it, so it is registered and run like ours.
* **Bring your own Ultralytics weights** (kind ``"ultralytics"``): a YOLO ``.pt`` file, run
  through the ``ultralytics`` package where the user has installed it (it is AGPL: never a
  SkyQuery dependency, and nothing here imports it until such a model is loaded). Its boxes
  of the chosen class become per-cell scores (:func:`boxes_to_cells`: the best score of the
  boxes centred in each cell), so peaks, world polygons and the store are the same as ours.
  :func:`import_ultralytics` checks the weights and the class and writes the directory.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np

from skyquery.arrays import Float32Array, FloatArray, Image
from skyquery.detect.registry import (
    MODEL_ONNX,
    MODEL_YOLO,
    ModelDirError,
    ModelInfo,
    write_model_dir,
)

#: Colour difference (8-bit levels) at which background subtraction scores 1 - 1/e.
CHANGE_SCALE_DN = 25.0


class BackgroundBackend:
    """Background subtraction over a 9-channel stack (see the module docstring)."""

    def __init__(self, cell_px: int) -> None:
        self.cell_px = cell_px

    def heatmaps(self, batch: Image) -> Float32Array:
        """Per-cell change scores of a (N, H, W, 9) batch."""
        x = batch.astype(np.int16)
        cur = x[..., 0:3]
        d = np.maximum(
            np.abs(cur - x[..., 3:6]).max(axis=-1), np.abs(cur - x[..., 6:9]).max(axis=-1)
        ).astype(np.float32)
        n, h, w = d.shape
        c = self.cell_px
        cells = d.reshape(n, h // c, c, w // c, c).mean(axis=(2, 4))
        return np.asarray(1.0 - np.exp(-cells / CHANGE_SCALE_DN), dtype=np.float32)


class OnnxBackend:
    """A user's ONNX detector through ONNX Runtime (CPU)."""

    def __init__(self, path: Path, threads: int | None = None) -> None:
        import onnxruntime as ort

        opts = ort.SessionOptions()
        if threads is not None:
            opts.intra_op_num_threads = threads
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own untyped errors for a bad file
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ModelDirError(f"expected an ONNX model at {path}, got one ONNX Runtime "
                                f"cannot load ({first})") from None  # fmt: skip
        self.input = self.session.get_inputs()[0].name

    def heatmaps(self, batch: Image) -> Float32Array:
        """Scores of a (N, H, W, C) uint8 batch."""
        x = np.ascontiguousarray(batch.transpose(0, 3, 1, 2), dtype=np.float32) / 255.0
        y = np.asarray(self.session.run(None, {self.input: x})[0], dtype=np.float32)
        if y.ndim == 4:
            y = y[:, 0]
        return y


def boxes_to_cells(
    xy_px: FloatArray, score: FloatArray, h: int, w: int, cell_px: int
) -> Float32Array:
    """Per-cell scores (h / cell, w / cell) from box centres: each cell's best score."""
    out = np.zeros((h // cell_px, w // cell_px), np.float32)
    if len(score) == 0:
        return out
    c = np.floor(np.asarray(xy_px, np.float64) / cell_px).astype(np.int64)
    ok = (c[:, 0] >= 0) & (c[:, 0] < out.shape[1]) & (c[:, 1] >= 0) & (c[:, 1] < out.shape[0])
    np.maximum.at(out, (c[ok, 1], c[ok, 0]), np.asarray(score, np.float32)[ok])
    return out


def _ultralytics_yolo(path: Path) -> Any:
    """Ultralytics' YOLO model of ``path``, or one error line saying what is missing."""
    try:
        from ultralytics import YOLO
    except ImportError:
        raise ModelDirError(
            f"expected the ultralytics package to run {path} (pip install ultralytics; it is "
            "AGPL-licensed and not a SkyQuery dependency), found it not installed"
        ) from None
    try:
        return YOLO(str(path))
    except Exception as e:  # ultralytics raises many types for a bad file
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ModelDirError(f"expected Ultralytics weights at {path}, got a file it cannot "
                            f"load ({first})") from None  # fmt: skip


def _class_id(names: Any, wanted: str, path: Path) -> int:
    """The id of class ``wanted`` among a YOLO model's ``names`` ({id: name} or a list)."""
    table = dict(names) if isinstance(names, dict) else dict(enumerate(names))
    for k, v in table.items():
        if str(v) == wanted:
            return int(k)
    have = sorted(map(str, table.values()))
    raise ModelDirError(f"expected class {wanted!r} among the classes of {path}, got {have}")


class UltralyticsBackend:
    """A user's YOLO weights through the ultralytics package, as per-cell scores."""

    def __init__(self, path: Path, source_class: str, cell_px: int) -> None:
        self.model = _ultralytics_yolo(path)
        self.class_id = _class_id(self.model.names, source_class, path)
        self.cell_px = cell_px

    def heatmaps(self, batch: Image) -> Float32Array:
        """Scores of a (N, H, W, C) uint8 batch (its current frame, BGR as Ultralytics takes
        numpy images)."""
        n, h, w = batch.shape[:3]
        frames = [np.ascontiguousarray(b[..., :3]) for b in batch]
        results = self.model.predict(frames, verbose=False, conf=0.01, imgsz=(h, w))
        out = np.zeros((n, h // self.cell_px, w // self.cell_px), np.float32)
        for k, r in enumerate(results):
            b = r.boxes
            cls = np.asarray(b.cls.cpu().numpy() if hasattr(b.cls, "cpu") else b.cls)
            xywh = np.asarray(b.xywh.cpu().numpy() if hasattr(b.xywh, "cpu") else b.xywh)
            conf = np.asarray(b.conf.cpu().numpy() if hasattr(b.conf, "cpu") else b.conf)
            m = cls.astype(np.int64) == self.class_id
            out[k] = boxes_to_cells(xywh[m, :2], conf[m], h, w, self.cell_px)
        return out


def backend_for(info: ModelInfo, model_dir: Path) -> Any:
    """The backend of a weightless, ONNX or Ultralytics model directory."""
    if info.kind == "background":
        return BackgroundBackend(info.cell_px)
    if info.kind == "onnx":
        return OnnxBackend(model_dir / MODEL_ONNX)
    if info.kind == "ultralytics":
        return UltralyticsBackend(
            model_dir / MODEL_YOLO, info.source_class or info.cls, info.cell_px
        )
    raise ModelDirError(
        f"expected a background, onnx or ultralytics model in {model_dir}, got {info.kind}"
    )


def background_model(out: str | Path, cls: str, size_m: tuple[float, float], m_per_px: float,
                     dt_s: float = 0.4, long_gap_s: float = 20.0) -> Path:  # fmt: skip
    """Write the model directory of the classical baseline for one class."""
    info = ModelInfo(
        kind="background", cls=cls, size_m=size_m, m_per_px=m_per_px, in_channels=9,
        dt_s=dt_s, long_gap_s=long_gap_s,
    )  # fmt: skip
    return write_model_dir(out, info)


def import_onnx(
    onnx_path: str | Path,
    out: str | Path,
    *,
    cls: str,
    size_m: tuple[float, float],
    m_per_px: float,
    cell_px: int = 4,
) -> Path:
    """Make a model directory of an ONNX detector (checked by running it on a blank batch)."""
    src = Path(onnx_path)
    if not src.is_file():
        raise ModelDirError(f"expected an ONNX file at {src}, got a missing path")
    backend = OnnxBackend(src)
    shape = backend.session.get_inputs()[0].shape
    ch = shape[1] if len(shape) == 4 and isinstance(shape[1], int) else 3
    if ch not in (3, 9):
        raise ModelDirError(f"expected an ONNX input of 3 or 9 channels in {src}, got {ch}")
    probe = np.zeros((1, 8 * cell_px, 8 * cell_px, ch), np.uint8)
    try:
        out_shape = backend.heatmaps(probe).shape
    except Exception as e:  # a model that cannot run on the promised layout
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ModelDirError(f"expected {src} to run on (1, {ch}, H, W) float32, it failed "
                            f"({first})") from None  # fmt: skip
    if out_shape != (1, 8, 8):
        raise ModelDirError(
            f"expected {src} to give (N, 1, H/{cell_px}, W/{cell_px}) scores, got {out_shape} "
            f"for a {8 * cell_px} x {8 * cell_px} input"
        )
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, d / MODEL_ONNX)
    info = ModelInfo(
        kind="onnx", cls=cls, size_m=size_m, m_per_px=m_per_px, cell_px=cell_px, in_channels=ch
    )
    return write_model_dir(d, info)


#: Our class names in COCO's labels (what Ultralytics' stock models use).
COCO_NAMES = {"pedestrian": "person", "cyclist": "bicycle", "car": "car"}


def import_ultralytics(
    pt_path: str | Path,
    out: str | Path,
    *,
    cls: str,
    size_m: tuple[float, float],
    m_per_px: float,
    source_class: str | None = None,
    cell_px: int = 4,
) -> Path:
    """Make a model directory of Ultralytics YOLO weights (loaded once to check them and
    the class: ``source_class``, by default ``cls`` in COCO's labels)."""
    src = Path(pt_path)
    if not src.is_file():
        raise ModelDirError(f"expected an Ultralytics .pt file at {src}, got a missing path")
    wanted = source_class or COCO_NAMES.get(cls, cls)
    _class_id(_ultralytics_yolo(src).names, wanted, src)
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, d / MODEL_YOLO)
    info = ModelInfo(
        kind="ultralytics", cls=cls, size_m=size_m, m_per_px=m_per_px, cell_px=cell_px,
        in_channels=3, source_class=wanted,
    )  # fmt: skip
    return write_model_dir(d, info)
