"""A short simulated flight (rendered at quarter scale) and tiny models for the detect tests."""

from __future__ import annotations

from pathlib import Path

import onnx
import pytest
import torch
from onnx import TensorProto, helper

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


@pytest.fixture()
def cells_onnx(tmp_path: Path) -> Path:
    """A tiny ONNX detector: the brightness of each 4 x 4 cell (N, 3, H, W) -> (N, 1, H/4, W/4)."""
    mean = helper.make_node("ReduceMean", ["x"], ["m"], axes=[1], keepdims=1)
    pool = helper.make_node("AveragePool", ["m"], ["y"], kernel_shape=[4, 4], strides=[4, 4])
    graph = helper.make_graph(
        [mean, pool], "cells",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, ["N", 3, "H", "W"])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, ["N", 1, "h", "w"])],
    )  # fmt: skip
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    path = tmp_path / "cells.onnx"
    onnx.save(model, str(path))
    return path
