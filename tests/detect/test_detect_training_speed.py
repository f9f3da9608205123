"""What made the change-aware model lose to single-frame, and cars go missing, stays fixed.

* The learning-rate schedule was laid out over all epochs, so a run the time limit ended
  stopped mid-warm-up (the bench's change-aware pedestrians: one epoch at lr / 25).
* Augmentation warped the whole 9-channel frame for each 96 px crop (50 ms a crop).
* Peak suppression reached as far as the car's box side (3.6 m), so cars parked side by
  side (about 2 m apart) gave one peak for two cars.
* Our network runs through ONNX Runtime by default; its scores are torch's.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from skyquery.detect.infer import (
    Detector,
    OrtNetBackend,
    PeakParams,
    TorchBackend,
    load_detector,
    nms_cells_for,
)
from skyquery.detect.model import ChangeAwareNet
from skyquery.detect.registry import ModelInfo, write_model_dir
from skyquery.detect.train import Sample, TrainParams, lr_at, train, warp_crop
from skyquery.errors import ParamError


def _blob_samples(n: int, rng: np.random.Generator) -> list[Sample]:
    """Frames of noise with bright 4 px squares at known centres (a learnable class)."""
    out = []
    for k in range(n):
        img = rng.integers(60, 100, (64, 96, 9), dtype=np.uint8)
        xy = rng.uniform(8, [88, 56], (3, 2))
        for cx, cy in xy:
            img[int(cy) - 2 : int(cy) + 2, int(cx) - 2 : int(cx) + 2] = 250
        out.append(Sample(img, xy, "f", k))
    return out


def test_lr_schedule_known_values() -> None:
    """Warm-up from lr/25 to lr over 15 %, cosine to lr/1000 at the end, clamped outside."""
    assert lr_at(0.0, 1.0) == pytest.approx(0.04)
    assert lr_at(0.075, 1.0) == pytest.approx(0.52)
    assert lr_at(0.15, 1.0) == pytest.approx(1.0)
    assert lr_at(0.575, 1.0) == pytest.approx(0.001 + 0.999 * 0.5)
    assert lr_at(1.0, 1.0) == pytest.approx(0.001)
    assert lr_at(7.0, 2.0) == pytest.approx(0.002)


def test_a_time_limited_run_ends_annealed(tmp_path: Path) -> None:
    """A run that its time limit ends (long before its epochs) finishes at the schedule's
    last learning rate, not in its warm-up (the schedule follows time as well as steps)."""
    samples = _blob_samples(6, np.random.default_rng(0))
    p = TrainParams(
        cls="blob", m_per_px=0.1, size_m=0.4, epochs=10_000, steps_per_epoch=4, batch_size=2,
        crop_px=32, width=4, threads=1, time_limit_s=3.0, patience=10_000,
    )  # fmt: skip
    res = train(samples, p, tmp_path / "m")
    from skyquery.detect.registry import read_model_info

    m = read_model_info(tmp_path / "m").metrics
    assert m["steps"] < 10_000 * 4  # the time limit ended it
    # The last step ran late in the time limit, deep in the cosine: below half the warm-up's
    # lowest rate (lr / 25), which a schedule laid out over the 40 000 steps never left.
    assert m["final_lr"] <= 0.02 * p.lr
    assert res.seconds < 15.0


@pytest.mark.parametrize("flip", [False, True])
def test_warp_crop_equals_the_full_frame_warp(flip: bool) -> None:
    """The window warp gives cv2's full-frame warp, borders (reflected) included."""
    rng = np.random.default_rng(2)
    img = rng.integers(0, 255, (90, 150, 9), dtype=np.uint8)
    for centre in ((75.0, 45.0), (2.0, 3.0), (149.0, 88.0), (-20.0, 120.0)):
        M = cv2.getRotationMatrix2D(centre, 37.0, 1.2)
        M[:, 2] += np.array([24.0, 24.0]) - np.array(centre)
        if flip:
            M[0] = -M[0]
            M[0, 2] += 48
        ref = cv2.warpAffine(img, M, (48, 48), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REFLECT101)  # fmt: skip
        got = warp_crop(img, M, 48)
        assert got.shape == (48, 48, 9)
        assert np.abs(got.astype(int) - ref).max() <= 1
        # and within the interpolation's rounding of the exact (float) warp
        exact = cv2.warpAffine(img.astype(np.float32), M, (48, 48), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REFLECT101)  # fmt: skip
        assert np.abs(got - exact).mean() < 1.5


def test_nms_keeps_two_cars_parked_side_by_side() -> None:
    """Two cars 2 m apart at 0.25 m/px (cells of 1 m) give two peaks, at the right cells."""
    assert nms_cells_for(1.9, 0.25, 4) == 3  # reach 1 cell = 1 m < 0.6 * 1.9 m
    assert nms_cells_for(1.9, 0.15, 4) == 3
    assert nms_cells_for(1.9, 0.1, 4) == 5
    heat = np.zeros((12, 12), np.float32)
    gy, gx = np.mgrid[0:12, 0:12]
    for cx, s in ((4, 0.9), (6, 0.7)):  # centres 2 cells = 2 m apart on one row
        heat = np.maximum(heat, s * np.exp(-((gx - cx) ** 2 + (gy - 5) ** 2) / 1.6))

    class Fixed:
        def heatmaps(self, batch: np.ndarray) -> np.ndarray:
            return heat[None]

    info = ModelInfo(kind="background", cls="car", size_m=(3.6, 3.6), m_per_px=0.25,
                     spacing_m=1.9)  # fmt: skip
    det = Detector(info, Fixed(), PeakParams(min_score=0.1))
    x, _, s = det.detect_batch(np.zeros((1, 48, 48, 9), np.uint8))[0]
    assert len(x) == 2
    np.testing.assert_allclose(np.sort(x), [4.5 * 4, 6.5 * 4], atol=2.0)
    # Without a spacing, the box side rules (3.6 m: reach 2 cells) and one car is lost.
    info_box = ModelInfo(kind="background", cls="car", size_m=(3.6, 3.6), m_per_px=0.25)
    det_box = Detector(info_box, Fixed(), PeakParams(min_score=0.1))
    assert len(det_box.detect_batch(np.zeros((1, 48, 48, 9), np.uint8))[0][0]) == 1


def test_onnx_runtime_backend_gives_torch_scores(tmp_path: Path) -> None:
    """The default backend (ONNX Runtime) scores a stack as the torch network does."""
    torch.manual_seed(3)
    net = ChangeAwareNet(9, 8, 4)
    for m in net.modules():  # non-trivial batch-norm statistics
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.2, 0.2)
            m.running_var.uniform_(0.5, 2.0)
    torch.nn.init.normal_(net.head.weight, 0.0, 10.0)  # scores spread over (0, 1)
    torch.nn.init.zeros_(net.head.bias)  # type: ignore[arg-type]
    info = ModelInfo(kind="change-aware", cls="car", size_m=(3.6, 3.6), m_per_px=0.25, width=8)
    write_model_dir(tmp_path / "m", info, net.state_dict())
    batch = np.random.default_rng(4).integers(0, 255, (2, 40, 56, 9), dtype=np.uint8)
    det = load_detector(tmp_path / "m", threads=1)
    assert isinstance(det.backend, OrtNetBackend)
    ort_heat = det.backend.heatmaps(batch)
    other = ChangeAwareNet(9, 8, 4)
    torch.nn.init.zeros_(other.head.bias)  # type: ignore[arg-type]
    torch_heat = TorchBackend(other.eval()).heatmaps(batch)  # other weights
    ref = load_detector(tmp_path / "m", threads=1, backend="torch").backend.heatmaps(batch)
    assert ort_heat.shape == (2, 10, 14)
    assert ref.std() > 0.05
    np.testing.assert_allclose(ort_heat, ref, atol=1e-4)
    assert np.abs(torch_heat - ref).max() > 0.05  # the comparison can tell weights apart
    with pytest.raises(ParamError, match="expected a backend among auto, onnxruntime, torch"):
        load_detector(tmp_path / "m", backend="tpu")
