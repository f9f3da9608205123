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
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np

from skyquery.arrays import Float32Array, Image
from skyquery.detect.registry import MODEL_ONNX, ModelDirError, ModelInfo, write_model_dir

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


def backend_for(info: ModelInfo, model_dir: Path) -> Any:
    """The backend of a weightless or ONNX model directory."""
    if info.kind == "background":
        return BackgroundBackend(info.cell_px)
    if info.kind == "onnx":
        return OnnxBackend(model_dir / MODEL_ONNX)
    raise ModelDirError(f"expected a background or onnx model in {model_dir}, got {info.kind}")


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
