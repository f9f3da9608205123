"""AP by centre distance (hand-computed) and box AP (against pycocotools)."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

from skyquery.detect.evaluate import average_precision, box_ap, centre_ap
from skyquery.errors import ParamError


def test_centre_ap_hand_computed() -> None:
    """Two truths, three detections: hit (0.9), miss at 1.5 m (0.8), hit (0.7) -> AP 5/6.

    Ranked: TP, FP, TP; precision after interpolation is 1 up to recall 0.5 and 2/3 up
    to recall 1, so the 101-point mean is (51 * 1 + 50 * 2/3) / 101.
    """
    r = centre_ap(
        np.array([0, 0, 1]), np.array([[0.0, 0.0], [10.0, 1.5], [5.0, 5.5]]),
        np.array([0.9, 0.8, 0.7]),
        np.array([0, 1]), np.array([[0.3, 0.0], [5.0, 5.0]]),
    )  # fmt: skip
    assert r.ap == pytest.approx((51 + 50 * 2 / 3) / 101)
    assert (r.n_truth, r.n_detections, r.true_positives) == (2, 3, 2)


def test_centre_ap_one_match_per_truth_and_ignore() -> None:
    """A second detection on the same truth is a false positive; ignored truths do not count."""
    r = centre_ap(
        np.array([0, 0, 0]), np.array([[0.0, 0.0], [0.2, 0.0], [9.0, 9.0]]),
        np.array([0.9, 0.8, 0.7]),
        np.array([0, 0]), np.array([[0.0, 0.1], [9.0, 9.2]]),
        ignore=np.array([False, True]),
    )  # fmt: skip
    assert (r.n_truth, r.n_detections, r.true_positives) == (1, 2, 1)
    assert r.ap == pytest.approx(1.0)


def test_average_precision_edges() -> None:
    """No truth gives NaN, no detection 0, and a bad distance is refused."""
    assert np.isnan(average_precision(np.zeros(0), np.zeros(0, bool), 0))
    assert average_precision(np.zeros(0), np.zeros(0, bool), 3) == 0.0
    with pytest.raises(ParamError, match="max_dist_m > 0"):
        centre_ap(
            np.zeros(0), np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros((0, 2)), max_dist_m=0
        )


def test_box_ap_matches_pycocotools() -> None:
    """On random boxes over 6 images, box AP at IoU 0.5 equals pycocotools' AP50."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    rng = np.random.default_rng(4)
    tf, tb, pf, pb, ps = [], [], [], [], []
    for img in range(6):
        n = int(rng.integers(1, 6))
        xy = rng.uniform(0, 200, (n, 2))
        wh = rng.uniform(10, 40, (n, 2))
        boxes = np.column_stack([xy, xy + wh])
        tf += [img] * n
        tb.append(boxes)
        jitter = boxes + rng.normal(0, 5, boxes.shape)
        # Keep every box proper (positive width and height), as a detector gives them.
        jitter[:, 2:] = np.maximum(jitter[:, 2:], jitter[:, :2] + 2.0)
        keep = rng.random(n) < 0.8
        extra = np.column_stack([rng.uniform(0, 200, (2, 2)), rng.uniform(0, 200, (2, 2)) + 20])
        extra[:, 2:] = extra[:, :2] + 25
        d = np.vstack([jitter[keep], extra])
        pf += [img] * len(d)
        pb.append(d)
        ps.append(rng.random(len(d)))
    tb_, pb_, ps_ = np.vstack(tb), np.vstack(pb), np.concatenate(ps)
    ours = box_ap(np.array(pf), pb_, ps_, np.array(tf), tb_, iou=0.5)

    def xywh(b: np.ndarray) -> list[float]:
        return [float(b[0]), float(b[1]), float(b[2] - b[0]), float(b[3] - b[1])]

    gt = {
        "images": [{"id": i} for i in range(6)],
        "categories": [{"id": 1, "name": "car"}],
        "annotations": [
            {"id": k + 1, "image_id": int(f), "category_id": 1, "bbox": xywh(b),
             "area": float((b[2] - b[0]) * (b[3] - b[1])), "iscrowd": 0}
            for k, (f, b) in enumerate(zip(tf, tb_, strict=True))
        ],
    }  # fmt: skip
    dets = [
        {"image_id": int(f), "category_id": 1, "bbox": xywh(b), "score": float(s)}
        for f, b, s in zip(pf, pb_, ps_, strict=True)
    ]
    with contextlib.redirect_stdout(io.StringIO()):
        coco = COCO()
        coco.dataset = gt
        coco.createIndex()
        ev = COCOeval(coco, coco.loadRes(dets), "bbox")
        ev.params.iouThrs = np.array([0.5])
        ev.params.maxDets = [1000]
        ev.params.areaRng = [[0, 1e10]]
        ev.params.areaRngLbl = ["all"]
        ev.evaluate()
        ev.accumulate()
    p = ev.eval["precision"][0, :, 0, 0, 0]
    assert ours.ap == pytest.approx(float(np.mean(p)), abs=1e-9)
    assert 0.1 < ours.ap < 0.95  # neither trivial nor perfect
