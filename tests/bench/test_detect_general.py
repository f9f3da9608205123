"""bench/_detect_general.py: its centre AP on hand-made cases, and (with .venv-tv) a real run.

Also bench/_detect_general_data.py: the boxes of a simulated flight, and reading detections.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from skyquery.detect.data import from_groundtruth
from skyquery.detect.evaluate import centre_ap as skyquery_centre_ap
from skyquery.flight.groundtruth import groundtruth_dir, read_poses
from skyquery.flight.io import read_flight_dir

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import _detect_general as general
import _detect_general_data as gdata

ROOT = Path(__file__).resolve().parents[2]
TV_PYTHON = ROOT / ".venv-tv" / "bin" / "python"
SCRIPT = ROOT / "bench" / "_detect_general.py"


def test_centre_ap_hand_case() -> None:
    """3 truths, 4 detections ranked hit, miss, miss, hit: AP = (34 * 1 + 33 * 0.5) / 101.

    Detection 2 is nearer truth 0 than detection 1 is, but comes second by score, so it
    finds truth 0 taken and truth 1 out of reach; detection 3 is 20 px from the truth of
    image 1 (a miss at 13 px).
    """
    truth_image = np.array([0, 0, 1])
    truth_xy = np.array([[10.0, 10.0], [50.0, 50.0], [10.0, 10.0]])
    pred_image = np.array([0, 0, 1, 0])
    pred_xy = np.array([[12.0, 10.0], [11.0, 11.0], [30.0, 10.0], [55.0, 50.0]])
    score = np.array([0.9, 0.8, 0.7, 0.6])
    hit = general.match_centres(pred_image, pred_xy, score, truth_image, truth_xy, 13.0)
    assert hit.tolist() == [True, False, False, True]
    ap = general.centre_ap(pred_image, pred_xy, score, truth_image, truth_xy, hit_px=13.0)
    assert ap == pytest.approx(50.5 / 101)
    assert general.centre_ap(pred_image, pred_xy, score, truth_image, truth_xy, 25.0) == (
        pytest.approx((34 * 1.0 + 67 * 0.75) / 101)  # hit, miss, hit, hit
    )


def test_centre_ap_edge_cases() -> None:
    """No detections is AP 0, no truths is NaN, every truth found first is AP 1."""
    z, xy = np.zeros(0, np.int64), np.zeros((0, 2))
    one = np.array([[5.0, 5.0]])
    assert general.centre_ap(z, xy, np.zeros(0), np.array([0]), one) == 0.0
    assert np.isnan(general.centre_ap(np.array([0]), one, np.array([0.5]), z, xy))
    pi = np.array([0, 0])
    pxy = np.array([[5.0, 6.0], [90.0, 90.0]])
    assert general.centre_ap(pi, pxy, np.array([0.9, 0.1]), np.array([0]), one) == 1.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"hit_px": 0.0}, "expected hit_px > 0, got 0.0"),
        ({"pred_score": np.zeros(3)}, "expected columns of one length, got 2, 2, 3 detections"),
    ],
)
def test_centre_ap_rejects_bad_input(kwargs: dict[str, object], message: str) -> None:
    """A zero hit distance or columns of different lengths are refused, saying which."""
    args: dict[str, Any] = {
        "pred_image": np.zeros(2, np.int64), "pred_xy": np.zeros((2, 2)),
        "pred_score": np.zeros(2), "true_image": np.zeros(1, np.int64),
        "true_xy": np.zeros((1, 2)), **kwargs,
    }  # fmt: skip
    with pytest.raises(ValueError, match=message):
        general.centre_ap(**args)


def test_centre_ap_equals_skyquery_centre_ap() -> None:
    """On random scenes, the same AP as skyquery's centre_ap (metres taken as pixels)."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        nt, n_pred = int(rng.integers(1, 30)), int(rng.integers(0, 40))
        ti, pi = rng.integers(0, 4, nt), rng.integers(0, 5, n_pred)
        txy = rng.uniform(0, 100, (nt, 2))
        pxy = rng.uniform(0, 100, (n_pred, 2))
        near = rng.random(n_pred) < 0.6
        src = rng.integers(0, nt, n_pred)
        pxy[near] = txy[src[near]] + rng.normal(0, 6, (int(near.sum()), 2))
        pi[near] = ti[src[near]]
        ps = rng.random(n_pred)
        ours = general.centre_ap(pi, pxy, ps, ti, txy, hit_px=10.0)
        ref = skyquery_centre_ap(pi, pxy, ps, ti, txy, max_dist_m=10.0).ap
        assert ours == pytest.approx(ref, abs=1e-12)


# ------------------------------------------------------------------ the data helper


@pytest.fixture(scope="module")
def small_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 6 s survey flight over the small city at 480 x 270, 5 frames/s (seed 3)."""
    from skyquery.sim.simulate import SimulateParams, simulate

    out = tmp_path_factory.mktemp("general") / "f1"
    simulate(
        SimulateParams(
            world=ROOT / "examples/worlds/city_small.json",
            route=str(ROOT / "examples/worlds/routes/survey_200m.json"),
            out=out, minutes=0.1, seed=3, scale=0.25, fps=5.0,
        )
    )  # fmt: skip
    return out


def test_general_npz_boxes_are_true_centres_at_ground_scale(
    small_flight: Path, tmp_path: Path
) -> None:
    """Car boxes: the true in-image centres, 3.6 m wide at altitude / focal length m/px."""
    fd = read_flight_dir(small_flight)
    cam = fd.flight.camera
    path = gdata.general_npz([small_flight, small_flight], "car", tmp_path / "c.npz", 4)
    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    assert d["images"].shape == (8, cam.height_px, cam.width_px, 3)
    assert d["flight"].tolist() == [0] * 4 + [1] * 4
    assert d["frame_idx"][:4].tolist() == d["frame_idx"][4:].tolist()
    ann = from_groundtruth(small_flight, cam).of_class("car")
    fi = d["frame_idx"][d["box_image"]]
    for f in np.unique(d["frame_idx"]):
        m = (ann.frame_idx == f) & (ann.x_px >= 0) & (ann.x_px < cam.width_px)
        m &= (ann.y_px >= 0) & (ann.y_px < cam.height_px)
        got = general.box_centres(d["boxes"][(fi == f) & (d["box_image"] < 4)])
        np.testing.assert_allclose(got, np.column_stack([ann.x_px[m], ann.y_px[m]]), atol=1e-3)
    assert len(d["boxes"]) > 0
    poses = read_poses(groundtruth_dir(small_flight))
    h_m = poses.h_m[np.searchsorted(poses.frame_idx, fi)]
    side = d["boxes"][:, 2] - d["boxes"][:, 0]
    np.testing.assert_allclose(side, 3.6 * cam.K[0, 0] / h_m, rtol=0.05)
    np.testing.assert_allclose(d["boxes"][:, 3] - d["boxes"][:, 1], side, rtol=1e-6)


def test_general_npz_rejects_unknown_class(small_flight: Path, tmp_path: Path) -> None:
    """A class with no default box size is refused, naming the known ones."""
    with pytest.raises(ValueError, match=r"expected a class of .*'car'.*, got 'bus'"):
        gdata.general_npz([small_flight], "bus", tmp_path / "b.npz")


def test_read_detections_renames_columns(tmp_path: Path) -> None:
    """A detect output reads as the xmin_px .. ymax_px columns of bench/detect.py's score."""
    np.savez(
        tmp_path / "d.npz", frame_idx=np.array([3, 4]), x0=np.array([1.0, 2.0]),
        y0=np.array([5.0, 6.0]), x1=np.array([9.0, 8.0]), y1=np.array([7.0, 9.5]),
        score=np.array([0.9, 0.2]), flight=np.array([0, 1]), seconds=np.float64(1.5),
    )  # fmt: skip
    c = gdata.read_detections(tmp_path / "d.npz")
    assert sorted(c) == ["flight", "frame_idx", "score", "xmax_px", "xmin_px", "ymax_px", "ymin_px"]
    assert c["xmin_px"].tolist() == [1.0, 2.0] and c["ymax_px"].tolist() == [7.0, 9.5]
    assert c["frame_idx"].dtype == np.int64 and c["flight"].tolist() == [0, 1]


# ------------------------------------------------------------------ with .venv-tv


def _tv_ready() -> str | None:
    """Why the torchvision environment cannot run, or None when it can."""
    if not TV_PYTHON.is_file():
        return f"no {TV_PYTHON.relative_to(ROOT)} (the general detector's torchvision venv)"
    r = subprocess.run(
        [str(TV_PYTHON), "-c", "import torchvision"], capture_output=True, text=True, timeout=120
    )
    if r.returncode != 0:
        return f"{TV_PYTHON.relative_to(ROOT)} cannot import torchvision"
    return None


def _squares(n: int, seed: int, side: int = 12, size: int = 128) -> dict[str, Any]:
    """Noise images with 2 to 5 bright ``side`` px squares each, and their boxes."""
    rng = np.random.default_rng(seed)
    images = rng.normal(100, 20, (n, size, size, 3)).clip(0, 255).astype(np.uint8)
    boxes, box_image = [], []
    for i in range(n):
        # Squares on a coarse grid of cells, one per cell, so they never overlap.
        cells = rng.choice(16, int(rng.integers(2, 6)), replace=False)
        for c in cells:
            x0 = (c % 4) * 32 + int(rng.integers(2, 32 - side - 2))
            y0 = (c // 4) * 32 + int(rng.integers(2, 32 - side - 2))
            images[i, y0 : y0 + side, x0 : x0 + side] = 230
            boxes.append([x0, y0, x0 + side, y0 + side])
            box_image.append(i)
    return {
        "images": images, "boxes": np.asarray(boxes, np.float32),
        "box_image": np.asarray(box_image, np.int64), "frame_idx": np.arange(n, dtype=np.int64),
    }  # fmt: skip


def _run(*args: str) -> dict[str, Any]:
    return gdata.run_general(*args, timeout_s=300)


def test_trains_and_finds_squares(tmp_path: Path) -> None:
    """Trained 20 s from scratch on 24 noise images, it finds held-out squares (AP > 0.8)."""
    why = _tv_ready()
    if why is not None:
        pytest.skip(why)
    np.savez(tmp_path / "train.npz", **_squares(24, seed=0))
    test = _squares(8, seed=1)
    np.savez(tmp_path / "test.npz", **test)
    res = _run(
        "train", "--data", str(tmp_path / "train.npz"), "--out", str(tmp_path / "m"),
        "--budget-s", "20", "--clock", "cpu", "--seed", "0", "--threads", "1", "--crop-px", "128",
        "--eval-every-s", "10", "--val-images", "0",
    )  # fmt: skip
    metrics = json.loads((tmp_path / "m" / "metrics.json").read_text())
    assert res["steps"] == metrics["steps"] and int(metrics["steps"]) > 0
    assert 20.0 <= float(metrics["train_seconds"]) < 40.0
    assert metrics["best_val_ap"] == max(h["val_ap"] for h in metrics["val_ap"])
    assert metrics["held_out_images"] == 5 and metrics["pyramid_layers"] == [1, 2, 3]
    det = _run(
        "detect", "--model", str(tmp_path / "m"), "--data", str(tmp_path / "test.npz"),
        "--out", str(tmp_path / "dets.npz"), "--threads", "1",
    )  # fmt: skip
    with np.load(tmp_path / "dets.npz") as z:
        d = {k: z[k] for k in z.files}
    assert det["detections"] == len(d["score"]) and float(d["seconds"]) > 0
    assert d["score"].min() >= 0.05
    pred_xy = np.column_stack([(d["x0"] + d["x1"]) / 2, (d["y0"] + d["y1"]) / 2])
    ap = general.centre_ap(
        d["frame_idx"], pred_xy, d["score"], test["box_image"],
        general.box_centres(test["boxes"]), hit_px=4.0,
    )  # fmt: skip
    assert ap > 0.8
    t = _run("time", "--model", str(tmp_path / "m"), "--data", str(tmp_path / "test.npz"),
             "--n", "2", "--threads", "1")  # fmt: skip
    assert float(t["fps_1080p"]) > 0
    assert t["ms_per_frame_1080p"] == pytest.approx(1000 / float(t["fps_1080p"]), rel=0.01)
