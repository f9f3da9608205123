"""bench/_detect_general_run.py: the validation split and the painting-over of ignore zones."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import _detect_general_run as gr


def test_validation_images_are_each_flights_last_fifth_and_come_last() -> None:
    order = gr.val_last_order([5, 10, 1])
    # Flight 0: 5 images, 1 for validation; flight 1: 10, 2; flight 2: one image, none.
    assert order[:13] == [(0, i) for i in range(4)] + [(1, i) for i in range(8)] + [(2, 0)]
    assert order[13:] == [(0, 4), (1, 8), (1, 9)]
    assert len(order) == 16 and len(set(order)) == 16
    # The script holds out the file's last round(0.2 * 16) = 3 images: exactly these.
    assert order[-3:] == [(0, 4), (1, 8), (1, 9)]


def test_inpaint_removes_a_bright_disk_inside_the_zone_only() -> None:
    img = np.full((60, 80, 3), 90, np.uint8)
    img[:, 60:] = 30  # an edge outside the zone that must stay
    import cv2

    cv2.circle(img, (25, 30), 5, (250, 250, 250), -1)
    out = gr.inpaint_zones(img, np.array([[25.0, 30.0, 8.0]]))
    assert abs(int(out[30, 25, 0]) - 90) <= 5
    assert (out[:, 62:] == 30).all()
    assert gr.inpaint_zones(img, np.zeros((0, 3))) is img
