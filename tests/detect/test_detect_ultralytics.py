"""Bring your own Ultralytics weights: boxes of the chosen class become our detections.

The ultralytics package is AGPL and never installed with SkyQuery, so these tests put a
stand-in module under its name: a ``YOLO`` whose ``predict`` finds the bright squares of a
picture (and, of another class, the dark ones), with the result layout Ultralytics returns
(``r.boxes.xywh``, ``.conf``, ``.cls``; ``model.names``). What is tested is our side: the
import checks, the class mapping, the boxes to per-cell scores, peaks, and picture pixels.
"""

from __future__ import annotations

import sys
import types
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

from skyquery.detect.baselines import boxes_to_cells, import_ultralytics
from skyquery.detect.infer import PeakParams, detect_image, load_detector
from skyquery.detect.registry import ModelDirError, read_model_info


class _Boxes:
    def __init__(self, xywh: np.ndarray, conf: np.ndarray, cls: np.ndarray) -> None:
        self.xywh, self.conf, self.cls = xywh, conf, cls


class _FakeYOLO:
    """Finds 16 x 16 squares: bright ones are class 0 ('person'), dark ones class 2."""

    names: ClassVar[dict[int, str]] = {0: "person", 1: "bicycle", 2: "car"}
    calls: ClassVar[list[tuple[int, ...]]] = []

    def __init__(self, path: str) -> None:
        if Path(path).read_bytes() != b"fake yolo weights":
            raise RuntimeError("invalid load key, 'x'")

    def predict(self, frames: list[np.ndarray], **kw: Any) -> list[Any]:
        out = []
        for f in frames:
            _FakeYOLO.calls.append(f.shape)
            g = f.mean(axis=2)
            rows = []
            for cls_id, mask in ((0, g > 200), (2, (g < 30) & (g > 0))):
                ys, xs = np.nonzero(mask)
                if len(xs):
                    # One box per 16 px block of the mask (the squares are 16 px apart).
                    for bx, by in {(x // 16, y // 16) for x, y in zip(xs, ys, strict=True)}:
                        m = (xs // 16 == bx) & (ys // 16 == by)
                        rows.append([xs[m].mean(), ys[m].mean(), 16, 16, 0.9, cls_id])
            a = np.array(rows, float).reshape(-1, 6)
            out.append(types.SimpleNamespace(boxes=_Boxes(a[:, :4], a[:, 4], a[:, 5])))
        return out


@pytest.fixture()
def fake_ultralytics(monkeypatch: pytest.MonkeyPatch) -> None:
    mod = types.ModuleType("ultralytics")
    mod.YOLO = _FakeYOLO  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "ultralytics", mod)


@pytest.fixture()
def weights(tmp_path: Path) -> Path:
    p = tmp_path / "yolo.pt"
    p.write_bytes(b"fake yolo weights")
    return p


def test_boxes_to_cells_keeps_each_cells_best_score() -> None:
    xy = np.array([[5.0, 5.0], [6.0, 7.0], [13.0, 1.0], [-1.0, 3.0], [40.0, 3.0]])
    s = np.array([0.3, 0.8, 0.5, 0.9, 0.9])
    c = boxes_to_cells(xy, s, 8, 16, 4)
    assert c.shape == (2, 4)
    # (5, 5) and (6, 7) share cell (col 1, row 1): the better 0.8; (13, 1) is (3, 0).
    assert c[1, 1] == pytest.approx(0.8) and c[0, 3] == pytest.approx(0.5)
    assert np.count_nonzero(c) == 2  # the two outside the picture are dropped


def test_pedestrians_from_a_yolo_person_class_in_picture_pixels(
    fake_ultralytics: None, weights: Path, tmp_path: Path
) -> None:
    d = import_ultralytics(weights, tmp_path / "m", cls="pedestrian", size_m=(0.6, 0.6),
                           m_per_px=0.05)  # fmt: skip
    info = read_model_info(d)
    assert (info.kind, info.source_class, info.in_channels) == ("ultralytics", "person", 3)
    img = np.full((200, 320, 3), 120, np.uint8)
    img[40:56, 100:116] = 255  # a bright square (person) centred (107.5, 47.5)
    img[140:156, 240:256] = 10  # a dark one (car): not a pedestrian
    det = load_detector(d, peaks=PeakParams(min_score=0.2))
    # The picture is 0.025 m/px, the model's 0.05: it runs on a half-size frame and the
    # centre comes back in the picture's pixels.
    x, y, s = detect_image(det, img, m_per_px=0.025)
    assert len(x) == 1
    assert np.hypot(x[0] - 107.5, y[0] - 47.5) < 8.0
    assert s[0] == pytest.approx(0.9, abs=0.01)
    assert _FakeYOLO.calls[-1][:2] == (100, 160)


def test_import_refusals(fake_ultralytics: None, weights: Path, tmp_path: Path) -> None:
    with pytest.raises(ModelDirError, match=r"expected class 'truck' among the classes"):
        import_ultralytics(weights, tmp_path / "m", cls="truck", size_m=(8.0, 8.0),
                           m_per_px=0.1)  # fmt: skip
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"x")
    with pytest.raises(ModelDirError, match="got a file it cannot load"):
        import_ultralytics(bad, tmp_path / "m2", cls="car", size_m=(4.0, 4.0), m_per_px=0.1)
    with pytest.raises(ModelDirError, match="got a missing path"):
        import_ultralytics(tmp_path / "no.pt", tmp_path / "m3", cls="car", size_m=(4.0, 4.0),
                           m_per_px=0.1)  # fmt: skip


def test_without_the_package_one_error_line(
    monkeypatch: pytest.MonkeyPatch, weights: Path, tmp_path: Path, cli: Any
) -> None:
    monkeypatch.setitem(sys.modules, "ultralytics", None)  # import fails
    code, _, err = cli("detect", "import", weights, "--out", tmp_path / "m", "--class", "car",
                       "--size-m", "4.5", "--m-per-px", "0.1")  # fmt: skip
    assert code == 2
    assert err.count("\n") == 1
    assert "expected the ultralytics package" in err and "not a SkyQuery dependency" in err
    assert not (tmp_path / "m").exists()


def test_cli_import_onnx_then_register(cli: Any, cells_onnx: Path, tmp_path: Path) -> None:
    code, out, err = cli("detect", "import", cells_onnx, "--out", tmp_path / "m", "--class",
                         "car", "--size-m", "4.5", "--m-per-px", "0.2")  # fmt: skip
    assert code == 0, err
    info = read_model_info(tmp_path / "m")
    assert (info.kind, info.cls, info.size_m, info.m_per_px) == ("onnx", "car", (4.5, 4.5), 0.2)
    code, out, err = cli("detect", "register", "mine", tmp_path / "m", "--store",
                         tmp_path / "p.duckdb")  # fmt: skip
    assert code == 0, err
    assert "(onnx, car)" in out
    code, _, err = cli("detect", "import", tmp_path / "x.tflite", "--out", tmp_path / "n",
                       "--class", "car", "--size-m", "4.5", "--m-per-px", "0.2")  # fmt: skip
    assert code == 2 and "expected an .onnx model or Ultralytics .pt weights" in err
