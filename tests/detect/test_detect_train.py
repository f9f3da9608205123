"""Training on a simulated flight: it learns, it is reproducible, bad input is refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from skyquery.detect.data import from_groundtruth
from skyquery.detect.evaluate import centre_ap
from skyquery.detect.infer import Detector, PeakParams, TorchBackend, detect_flight, load_detector
from skyquery.detect.model import ChangeAwareNet
from skyquery.detect.registry import WEIGHTS_PT, read_model_info
from skyquery.detect.train import TrainParams, _split, flight_samples, train, validation_ap
from skyquery.errors import ParamError
from skyquery.flight.groundtruth import groundtruth_dir, read_objects
from skyquery.flight.io import read_flight_dir

TINY = {"m_per_px": 0.3, "size_m": 3.6, "width": 8, "crop_px": 64, "batch_size": 8,
        "max_frames": 30, "threads": 1}  # fmt: skip


@pytest.fixture(scope="module")
def car_samples(sim_flight: Path) -> list:  # type: ignore[type-arg]
    """Stacks of 30 frames of the flight, warped with the true poses."""
    return flight_samples(sim_flight, TrainParams(cls="car", **TINY), poses="truth")


def test_samples_carry_the_true_centres(sim_flight: Path, car_samples: list) -> None:  # type: ignore[type-arg]
    """Each sample's centres are its frame's true cars, scaled to processing pixels."""
    fd = read_flight_dir(sim_flight)
    ann = from_groundtruth(sim_flight, fd.flight.camera).of_class("car").by_frame()
    s = next(x for x in car_samples if len(x.centres_px))
    h, w = s.image.shape[:2]
    assert s.image.shape[2] == 9
    scale = np.array([w / fd.flight.camera.width_px, h / fd.flight.camera.height_px])
    np.testing.assert_allclose(s.centres_px, ann[s.frame_idx] * scale)


def test_a_tiny_model_learns_cars(sim_flight: Path, car_samples: list, tmp_path: Path) -> None:  # type: ignore[type-arg]
    """A few seconds of training beats the untrained network on held-out frames by far."""
    p = TrainParams(cls="car", epochs=8, steps_per_epoch=15, patience=8, lr=8e-3, **TINY)
    res = train(car_samples, p, tmp_path / "car")
    # The same network untrained, on the same held-out frames, finds next to nothing.
    torch.manual_seed(0)
    info = read_model_info(tmp_path / "car")
    untrained = Detector(info, TorchBackend(ChangeAwareNet(9, info.width)), PeakParams(0.02))
    base = validation_ap(untrained, _split(car_samples, p.val_fraction)[1], 0.3)
    assert base < 0.05
    assert res.best_ap >= 0.2
    assert info.metrics["best_val_ap"] == pytest.approx(res.best_ap, abs=1e-4)
    # Over the whole flight (true poses here), its detections land on true cars in metres.
    fd = read_flight_dir(sim_flight)
    det = load_detector(tmp_path / "car", peaks=PeakParams(min_score=0.05))
    cols = detect_flight(fd, None, det)
    objs = read_objects(groundtruth_dir(sim_flight))
    car = objs.cls == "car"
    r = centre_ap(
        cols["frame_idx"], np.column_stack([cols["x_m"], cols["y_m"]]), cols["score"],
        objs.frame_idx[car], np.column_stack([objs.x_m[car], objs.y_m[car]]),
    )  # fmt: skip
    assert r.ap >= 0.1
    assert set(cols["model"]) == {"car"}


def test_same_seed_same_weights(car_samples: list, tmp_path: Path) -> None:  # type: ignore[type-arg]
    """The same inputs and seed give identical weights; another seed gives others."""
    p = TrainParams(cls="car", epochs=1, steps_per_epoch=3, **TINY)
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        train(car_samples, TrainParams(**{**p.__dict__, "seed": seed}), tmp_path / name)
    a, b, c = (torch.load(tmp_path / n / WEIGHTS_PT, weights_only=True) for n in "abc")
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"cls": "boat"}, "expected --m-per-px and --size-m for class 'boat'"),
        ({"cls": "car", "epochs": 0}, "expected epochs >= 1, got 0"),
        ({"cls": "car", "crop_px": 50}, "expected crop_px a multiple of 8"),
        ({"cls": "car", "val_fraction": 1.0}, r"expected val_fraction in \(0, 1\)"),
    ],
)
def test_bad_params(kwargs: dict, match: str) -> None:  # type: ignore[type-arg]
    """Bad training options are refused, saying what was expected."""
    with pytest.raises(ParamError, match=match):
        TrainParams(**kwargs)


def test_no_objects_of_the_class(car_samples: list, tmp_path: Path) -> None:  # type: ignore[type-arg]
    """Training a class the frames do not hold is refused."""
    empty = [type(s)(s.image, np.zeros((0, 2)), s.flight, s.frame_idx) for s in car_samples]
    with pytest.raises(ParamError, match="expected objects of class 'car'"):
        train(empty, TrainParams(cls="car", **TINY), tmp_path / "m")
