"""Model directories: written, read back, and refused with one clear line when wrong."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from skyquery.detect.infer import load_detector
from skyquery.detect.model import ChangeAwareNet
from skyquery.detect.registry import (
    FORMAT_VERSION,
    MODEL_JSON,
    WEIGHTS_PT,
    ModelDirError,
    ModelInfo,
    read_model_info,
    write_model_dir,
)


def _write(d: Path, width: int = 8) -> Path:
    info = ModelInfo(kind="change-aware", cls="car", size_m=(3.6, 3.6), m_per_px=0.2, width=width)
    return write_model_dir(d, info, ChangeAwareNet(9, width).state_dict())


def test_round_trip(tmp_path: Path) -> None:
    """What is written is read back: class, size, resolution, and weights that load."""
    d = _write(tmp_path / "m")
    info = read_model_info(d)
    assert (info.kind, info.cls, info.size_m, info.m_per_px) == (
        "change-aware",
        "car",
        (3.6, 3.6),
        0.2,
    )
    det = load_detector(d)
    assert det.info == info
    doc = json.loads((d / MODEL_JSON).read_text())
    assert doc["format_version"] == FORMAT_VERSION


def _corrupt_json(d: Path) -> None:
    (d / MODEL_JSON).write_text("{not json")


def _other_version(d: Path) -> None:
    doc = json.loads((d / MODEL_JSON).read_text())
    doc["format_version"] = FORMAT_VERSION + 1
    (d / MODEL_JSON).write_text(json.dumps(doc))


def _unknown_key(d: Path) -> None:
    doc = json.loads((d / MODEL_JSON).read_text())
    doc["colour"] = "red"
    (d / MODEL_JSON).write_text(json.dumps(doc))


def _bad_value(d: Path) -> None:
    doc = json.loads((d / MODEL_JSON).read_text())
    doc["m_per_px"] = -1
    (d / MODEL_JSON).write_text(json.dumps(doc))


@pytest.mark.parametrize(
    ("spoil", "match"),
    [
        (lambda d: (d / MODEL_JSON).unlink(), "expected model.json in model directory"),
        (_corrupt_json, "expected JSON in .*unreadable"),
        (
            _other_version,
            f"expected model format version {FORMAT_VERSION}.*got {FORMAT_VERSION + 1}",
        ),
        (_unknown_key, r"got unknown \['colour'\]"),
        (_bad_value, r"expected m_per_px in \[0.005, 5\], got -1"),
        (lambda d: (d / WEIGHTS_PT).unlink(), "expected weights.pt in model directory"),
        (lambda d: (d / WEIGHTS_PT).write_bytes(b"garbage"), "got a corrupt file"),
    ],
)
def test_bad_directories(tmp_path: Path, spoil, match: str) -> None:  # type: ignore[no-untyped-def]
    """Each kind of broken model directory gives its own one-line ModelDirError."""
    d = _write(tmp_path / "m")
    spoil(d)
    with pytest.raises(ModelDirError, match=match) as e:
        load_detector(d)
    assert "\n" not in str(e.value)


def test_missing_and_file(tmp_path: Path) -> None:
    """A missing path and a file are refused, saying which."""
    with pytest.raises(ModelDirError, match="got a missing path"):
        read_model_info(tmp_path / "nope")
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(ModelDirError, match="got a file"):
        read_model_info(f)


def test_weights_of_another_network(tmp_path: Path) -> None:
    """Weights that do not fit the network model.json describes are refused."""
    d = _write(tmp_path / "m", width=8)
    torch.save(ChangeAwareNet(9, 12).state_dict(), d / WEIGHTS_PT)
    with pytest.raises(ModelDirError, match="expected weights of the network"):
        load_detector(d)
