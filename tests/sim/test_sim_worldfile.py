"""World files: $SKYQUERY_SHARED_DATA paths, and one error line for a folder or a missing file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from skyquery.errors import ParamError
from skyquery.sim.worldfile import load_world, shared_data_dir

ROOT = Path(__file__).resolve().parents[2]


def _tiny_mosaic(d: Path) -> None:
    """A 20 x 10 px stand-in for the Aukerman mosaic under ``d/imagery``."""
    (d / "imagery").mkdir(parents=True)
    rgb = np.full((10, 20, 3), 90, dtype=np.uint8)
    Image.fromarray(rgb).save(d / "imagery/aukerman_orthomosaic.png")


def test_aukerman_example_resolves_through_the_env_var(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With SKYQUERY_SHARED_DATA set, the shipped world reads the image there, from any cwd."""
    _tiny_mosaic(tmp_path / "data")
    monkeypatch.setenv("SKYQUERY_SHARED_DATA", str(tmp_path / "data"))
    monkeypatch.chdir(tmp_path)
    w = load_world(ROOT / "examples/worlds/aukerman_park.json")
    assert w.ortho is not None and w.ortho.photo.rgba.shape == (10, 20, 4)
    # 20 x 10 px at 0.45 m/px, centred on the anchor.
    assert w.ortho.photo.bounds_m == pytest.approx((-4.5, -2.25, 4.5, 2.25))


def test_shared_data_defaults_beside_the_project(monkeypatch: pytest.MonkeyPatch) -> None:
    """Unset, the shared folder is ../shared/data beside the project root."""
    monkeypatch.delenv("SKYQUERY_SHARED_DATA", raising=False)
    assert shared_data_dir() == ROOT.parent / "shared" / "data"


def test_missing_shared_image_names_the_variable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An empty shared folder gives one ParamError naming the variable and the path tried."""
    monkeypatch.setenv("SKYQUERY_SHARED_DATA", str(tmp_path))
    with pytest.raises(ParamError, match=r"SKYQUERY_SHARED_DATA = .*got no such file") as e:
        load_world(ROOT / "examples/worlds/aukerman_park.json")
    assert str(tmp_path / "imagery/aukerman_orthomosaic.png") in str(e.value)


def test_braced_variable_in_a_user_world(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``${SKYQUERY_SHARED_DATA}/...`` works as well in a user's world file."""
    _tiny_mosaic(tmp_path / "data")
    monkeypatch.setenv("SKYQUERY_SHARED_DATA", str(tmp_path / "data"))
    wf = tmp_path / "w.json"
    img = "${SKYQUERY_SHARED_DATA}/imagery/aukerman_orthomosaic.png"
    wf.write_text(json.dumps({"kind": "orthophoto", "image": img, "image_resolution_m": 1.0}))
    w = load_world(wf)
    assert w.ortho is not None and w.ortho.photo.bounds_m == pytest.approx((-10, -5, 10, 5))


def test_world_path_that_is_a_folder(tmp_path: Path) -> None:
    """A folder given as a world file is a ParamError, not an IsADirectoryError."""
    with pytest.raises(ParamError, match=r"expected a world file at .*, got a folder"):
        load_world(tmp_path)
