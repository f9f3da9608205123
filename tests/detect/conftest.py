"""A short simulated flight (rendered at quarter scale) and tiny models for the detect tests."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _few_threads() -> None:
    """Tests share two cores with others: one torch thread."""
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def sim_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 24 s survey flight over the small city at 480 x 270, 5 frames/s (seed 3)."""
    from skyquery.sim.simulate import SimulateParams, simulate

    out = tmp_path_factory.mktemp("detect") / "f1"
    simulate(
        SimulateParams(
            world=ROOT / "examples/worlds/city_small.json",
            route=str(ROOT / "examples/worlds/routes/survey_200m.json"),
            out=out,
            minutes=0.4,
            seed=3,
            scale=0.25,
            fps=5.0,
        )
    )
    return out
