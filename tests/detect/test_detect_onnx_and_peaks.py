"""Peaks and NMS, and a user's ONNX model run on a picture through the same interface."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

from skyquery.detect.baselines import import_onnx
from skyquery.detect.infer import PeakParams, detect_image, find_peaks, load_detector
from skyquery.detect.registry import ModelDirError


def test_peaks_nms_and_order() -> None:
    """Neighbouring high cells give one peak; peaks come highest first, at most max_peaks."""
    h = np.zeros((10, 10), np.float32)
    h[2, 2], h[2, 3] = 0.8, 0.7  # one object spread over two cells
    h[7, 7] = 0.9
    h[5, 0] = 0.04  # below min_score
    x, y, s = find_peaks(h, 4, 0.05, 3, 10)
    assert s.tolist() == pytest.approx([0.9, 0.8])
    assert (x[0], y[0]) == (30.0, 30.0)
    assert x[1] == pytest.approx((2.5 + 0.7 / 1.5) * 4)
    assert len(find_peaks(h, 4, 0.05, 3, 1)[0]) == 1


def test_onnx_model_finds_bright_squares_in_picture_pixels(
    tmp_path: Path, cells_onnx: Path
) -> None:
    """Two white squares in a 0.05 m/px picture are found at their centres in its pixels."""
    d = import_onnx(
        cells_onnx, tmp_path / "m",
        cls="car", size_m=(1.0, 1.0), m_per_px=0.1,
    )  # fmt: skip
    img = np.zeros((200, 320, 3), np.uint8)
    img[40:56, 100:116] = 255  # centre (108, 48)
    img[140:156, 240:256] = 200  # centre (248, 148)
    det = load_detector(d, peaks=PeakParams(min_score=0.2))
    x, y, s = detect_image(det, img, m_per_px=0.05)
    assert len(x) == 2
    assert s[0] > s[1]
    assert np.hypot(x[0] - 108, y[0] - 48) < 2.0
    assert np.hypot(x[1] - 248, y[1] - 148) < 2.0


def test_onnx_import_refuses_a_bad_model(tmp_path: Path) -> None:
    """A file that is not ONNX, and a model of the wrong output shape, are refused."""
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ModelDirError, match="ONNX Runtime cannot load"):
        import_onnx(bad, tmp_path / "m", cls="car", size_m=(1.0, 1.0), m_per_px=0.1)
    ident = helper.make_model(
        helper.make_graph(
            [helper.make_node("Identity", ["x"], ["y"])], "id",
            [helper.make_tensor_value_info("x", TensorProto.FLOAT, ["N", 3, "H", "W"])],
            [helper.make_tensor_value_info("y", TensorProto.FLOAT, ["N", 3, "H", "W"])],
        ),
        opset_imports=[helper.make_opsetid("", 13)],
    )  # fmt: skip
    ident.ir_version = 8
    onnx.save(ident, str(tmp_path / "id.onnx"))
    with pytest.raises(ModelDirError, match=r"scores, got \(1, 32, 32\)"):
        import_onnx(
            tmp_path / "id.onnx", tmp_path / "m2", cls="car", size_m=(1.0, 1.0), m_per_px=0.1
        )
