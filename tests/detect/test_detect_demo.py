"""The demo's models are cached by a key of their inputs."""

from __future__ import annotations

from pathlib import Path

from skyquery.detect.baselines import background_model
from skyquery.detect.demo import (
    DEMO_MINUTES,
    DEMO_ROUTE,
    DEMO_WORLD,
    demo_key,
    demo_models,
    demo_params,
)
from skyquery.detect.train import TrainParams


def test_key_follows_the_inputs(tmp_path: Path) -> None:
    """The same inputs give the same key; another seed, world or parameter another."""
    p = {"car": TrainParams(cls="car")}
    k = demo_key(DEMO_WORLD, DEMO_ROUTE, 1, 2.0, 0.5, p)
    assert k == demo_key(DEMO_WORLD, DEMO_ROUTE, 1, 2.0, 0.5, dict(p))
    assert k != demo_key(DEMO_WORLD, DEMO_ROUTE, 2, 2.0, 0.5, p)
    assert k != demo_key(
        DEMO_WORLD, DEMO_ROUTE, 1, 2.0, 0.5, {"car": TrainParams(cls="car", seed=1)}
    )
    other = tmp_path / "w.json"
    other.write_bytes(DEMO_WORLD.read_bytes() + b" ")
    assert k != demo_key(other, DEMO_ROUTE, 1, 2.0, 0.5, p)


def test_cached_models_are_returned_without_training(tmp_path: Path) -> None:
    """With model directories under the key already there, nothing is simulated or trained."""
    params = demo_params()
    key = demo_key(DEMO_WORLD, DEMO_ROUTE, 1, DEMO_MINUTES, 0.5, params)
    for c in params:
        background_model(tmp_path / f"{c}-{key}", c, (1.0, 1.0), 0.1)
    dirs = demo_models(tmp_path)
    assert dirs == {c: tmp_path / f"{c}-{key}" for c in ("pedestrian", "car")}
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(d.name for d in dirs.values())
