"""Ignore zones in training: unlabelled objects (cars baked into an orthophoto) cost nothing."""

from __future__ import annotations

import numpy as np
import torch

from skyquery.detect.model import focal_loss
from skyquery.detect.train import (
    Sample,
    TrainParams,
    _gaussian_target,
    _loss_weight,
    augment,
    collect,
    in_zones,
    validation_ap,
)


def test_loss_weight_zeroes_the_cells_whose_centres_are_in_a_zone() -> None:
    # Cells of 4 px: cell (col 2, row 1) has its centre at (10, 6). A zone of radius 3 px
    # around (10, 6) holds only that cell's centre (the next ones are 4 px away).
    w = _loss_weight(np.array([[10.0, 6.0, 3.0]]), 4, 5, 4)
    assert w.shape == (4, 5)
    assert w.sum() == 19 and w[1, 2] == 0
    # Radius 4 reaches the four neighbours too (exactly 4 px away).
    assert _loss_weight(np.array([[10.0, 6.0, 4.0]]), 4, 5, 4).sum() == 15
    assert _loss_weight(np.zeros((0, 3)), 4, 5, 4).sum() == 20


def test_in_zones() -> None:
    zones = np.array([[0.0, 0.0, 1.0], [10.0, 0.0, 2.0]])
    pts = np.array([[0.5, 0.5], [1.0, 1.0], [11.9, 0.0], [5.0, 0.0]])
    assert in_zones(pts, zones).tolist() == [True, False, True, False]
    assert in_zones(pts, np.zeros((0, 3))).tolist() == [False] * 4


def test_focal_loss_ignores_what_the_weight_zeroes() -> None:
    """A peak of the target under a zero weight costs what no object there costs."""
    logits = torch.randn(1, 1, 8, 8, generator=torch.Generator().manual_seed(0))
    both = torch.from_numpy(_gaussian_target(np.array([[6.0, 6.0], [22.0, 22.0]]), 8, 8, 4, 1.0))
    one = torch.from_numpy(_gaussian_target(np.array([[6.0, 6.0]]), 8, 8, 4, 1.0))
    # The zone reaches 5 cells (5 sigma): past it the second Gaussian is below 4e-6.
    wt = torch.from_numpy(_loss_weight(np.array([[22.0, 22.0, 20.0]]), 8, 8, 4))
    masked_both = focal_loss(logits, both[None, None], wt[None, None])
    masked_one = focal_loss(logits, one[None, None], wt[None, None])
    torch.testing.assert_close(masked_both, masked_one, rtol=1e-5, atol=1e-5)
    assert not torch.isclose(focal_loss(logits, both[None, None]), masked_both)


def test_augment_moves_the_zones_with_the_centres() -> None:
    """A zone on an object's centre stays on it through rotation, scale and flips."""
    rng = np.random.default_rng(3)
    img = rng.integers(0, 255, (120, 160, 9), dtype=np.uint8)
    c = np.array([[80.0, 60.0], [30.0, 90.0]])
    s = Sample(img, c, "f", 0, np.array([[80.0, 60.0, 5.0], [30.0, 90.0, 8.0]]))
    for _ in range(20):
        _, xy, ign = augment(s, 64, rng, positive=True)
        np.testing.assert_allclose(ign[:, :2], xy)
        # The radius scales as the crop does (0.8 to 1.25), the same for both zones.
        k = ign[:, 2] / np.array([5.0, 8.0])
        assert 0.8 - 1e-9 <= k[0] <= 1.25 + 1e-9
        np.testing.assert_allclose(k[0], k[1])


def test_collect_scales_the_zones_to_processing_pixels() -> None:
    """Zones given in full-resolution pixels come out at the stack's scale."""
    from skyquery.detect.data import Annotations

    p = TrainParams(cls="car", m_per_px=0.2, size_m=3.6, single_frame=True, max_frames=5)
    # A nadir pose of 0.1 m/px: processing at 0.2 m/px halves every length.
    H = np.array([[0.1, 0.0, 0.0], [0.0, -0.1, 0.0], [0.0, 0.0, 1.0]])
    frames = [(k, float(k), np.zeros((80, 120, 3), np.uint8), H) for k in range(3)]
    ann = Annotations(
        np.array([1]), np.array([40.0]), np.array([20.0]),
        np.array(["car"], dtype=object), np.full((1, 4), np.nan),
    )  # fmt: skip
    out = collect(iter(frames), ann, {0, 1, 2}, p, "f", {1: np.array([[40.0, 20.0, 30.0]])})
    by = {s.frame_idx: s for s in out}
    np.testing.assert_allclose(by[1].centres_px, [[20.0, 10.0]])
    np.testing.assert_allclose(by[1].ignore_px, [[20.0, 10.0, 15.0]])
    assert by[0].ignore_px.shape == (0, 3)


class _Fixed:
    """A detector that always finds the same points (processing pixels), score 0.9."""

    def __init__(self, xy: list[tuple[float, float]]) -> None:
        self.xy = np.array(xy, float)

    def detect_batch(self, batch: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        return [(self.xy[:, 0], self.xy[:, 1], np.full(len(self.xy), 0.9))]


def test_validation_drops_detections_and_truths_in_zones() -> None:
    img = np.zeros((40, 40, 3), np.uint8)
    # One labelled car at (10, 10); an unlabelled one at (30, 30), inside a zone.
    s = Sample(img, np.array([[10.0, 10.0]]), "f", 0, np.array([[30.0, 30.0, 6.0]]))
    det = _Fixed([(10.0, 10.0), (30.0, 30.0)])
    assert validation_ap(det, [s], 0.1) == 1.0
    # The other way round: a car left undetected halves the recall (AP 0.5) unless its
    # zone says it is unlabelled.
    bare = Sample(img, np.array([[10.0, 10.0], [30.0, 30.0]]), "f", 0)
    assert validation_ap(_Fixed([(10.0, 10.0)]), [bare], 0.1) < 0.6
    zoned = Sample(img, np.array([[10.0, 10.0], [30.0, 30.0]]), "f", 0, s.ignore_px)
    assert validation_ap(_Fixed([(10.0, 10.0)]), [zoned], 0.1) == 1.0
