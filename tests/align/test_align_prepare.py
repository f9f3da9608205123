"""Frame preparation: gray conversion and downscaling at the processing scale."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from skyquery.align.keypoints import gray_std, prepare


@pytest.mark.parametrize(
    ("scale", "shape", "max_dn"),
    [(0.5, (540, 960), 0), (0.25, (270, 480), 1), (0.125, (135, 240), 1), (0.3, (324, 576), 0)],
)
def test_prepare_equals_inter_area_to_one_grey_level(scale, shape, max_dn) -> None:  # type: ignore[no-untyped-def]
    """Halvings (powers of two) or INTER_AREA (other scales) match INTER_AREA within 1 DN."""
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (1080, 1920, 3), dtype=np.uint8)
    ref = cv2.resize(
        cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), shape[::-1], interpolation=cv2.INTER_AREA
    )
    out = prepare(img, scale)
    assert out.shape == shape
    assert int(np.abs(out.astype(int) - ref).max()) <= max_dn


def test_gray_std_is_the_population_standard_deviation() -> None:
    """Half 0, half 100: standard deviation 50 (NumPy's definition)."""
    g = np.zeros((4, 6), np.uint8)
    g[:, 3:] = 100
    assert gray_std(g) == pytest.approx(50.0)
    assert gray_std(g) == pytest.approx(float(g.std()))
