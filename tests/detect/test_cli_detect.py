"""``skyquery detect``: register, run into the store, image rows, and one-line errors."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from skyquery.detect.baselines import background_model, import_onnx


@pytest.fixture()
def onnx_model(tmp_path: Path, cells_onnx: Path) -> Path:
    """The brightness-per-cell ONNX model as a model directory (0.1 m/px, 1 m boxes)."""
    return import_onnx(cells_onnx, tmp_path / "m", cls="car",
                       size_m=(1.0, 1.0), m_per_px=0.1)  # fmt: skip


def test_image_prints_rows_best_first(cli, onnx_model: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Two bright squares give two rows in the picture's pixels, the brighter first."""
    img = np.zeros((120, 200, 3), np.uint8)
    img[20:36, 40:56] = 160  # centre (48, 28)
    img[80:96, 140:156] = 255  # centre (148, 88)
    pic = tmp_path / "pic.png"
    cv2.imwrite(str(pic), img)
    code, out, err = cli("detect", "image", pic, "--model", onnx_model, "--m-per-px", "0.05",
                         "--min-score", "0.2")  # fmt: skip
    assert code == 0, err
    lines = out.strip().splitlines()
    assert lines[0] == "x_px,y_px,score"
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    assert len(rows) == 2
    assert np.hypot(*(rows[0, :2] - [148, 88])) < 2 and np.hypot(*(rows[1, :2] - [48, 28])) < 2
    assert rows[0, 2] > rows[1, 2]


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--m-per-px", "0"], "expected --m-per-px > 0"),
        (["--m-per-px", "0.05", "--min-score", "1.5"], r"expected --min-score in \[0, 1\)"),
    ],
)
def test_image_bad_options(cli, onnx_model: Path, tmp_path: Path, args: list, match: str) -> None:  # type: ignore[no-untyped-def,type-arg]
    """Bad options exit 2 with one error line."""
    pic = tmp_path / "p.png"
    cv2.imwrite(str(pic), np.zeros((40, 40, 3), np.uint8))
    code, _, err = cli("detect", "image", pic, "--model", onnx_model, *args)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: ")
    assert re.search(match, err)


def test_image_bad_inputs(cli, onnx_model: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A missing picture, a file that is no image, and a broken model each give one line."""
    code, _, err = cli(
        "detect", "image", tmp_path / "no.png", "--model", onnx_model, "--m-per-px", "0.05"
    )
    assert code == 2 and "expected an image file" in err
    junk = tmp_path / "junk.png"
    junk.write_text("text")
    code, _, err = cli("detect", "image", junk, "--model", onnx_model, "--m-per-px", "0.05")
    assert code == 2 and "expected an image OpenCV can read" in err
    pic = tmp_path / "p.png"
    cv2.imwrite(str(pic), np.zeros((40, 40, 3), np.uint8))
    (onnx_model / "model.json").write_text("{")
    code, _, err = cli("detect", "image", pic, "--model", onnx_model, "--m-per-px", "0.05")
    assert code == 2 and "expected JSON in" in err and err.count("\n") == 1


def test_register_run_and_resolve(cli, sim_flight: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """register records the name; run writes that model's rows (replacing only them), and
    the engine's store source serves them by name."""
    from skyquery.align.frames_table import FramesTable
    from skyquery.detect.data import true_cameras
    from skyquery.flight.io import read_flight_dir
    from skyquery.pipeline.context import StoreDetections
    from skyquery.store import Catalog, ingest_flight_dir
    from skyquery.store.models import model_dir, registered_models

    store = tmp_path / "p.duckdb"
    fd = read_flight_dir(sim_flight)
    cams = true_cameras(sim_flight, fd.flight.camera)
    fi = np.array(sorted(cams), dtype=np.int64)
    with Catalog.open(store) as cat:
        ingest_flight_dir(cat, sim_flight)
        fid = fd.flight.id
        cat.put_frames(fid, FramesTable(
            frame_idx=fi, t=fd.flight.start_t + fi / fd.flight.fps,
            H_img_to_world=np.stack([cams[int(f)].H_img_to_world() for f in fi]),
        ))  # fmt: skip
    bg = background_model(tmp_path / "bg", "pedestrian", (0.6, 0.6), 0.3)
    code, out, err = cli("detect", "register", "walkers", bg, "--store", store)
    assert code == 0, err
    code, _, err = cli("detect", "register", "bad name", bg, "--store", store)
    assert code == 2 and "expected a model NAME" in err
    code, out, err = cli("detect", "run", fid, "--model", "walkers", "--store", store)
    assert code == 0, err
    n = int(out.split()[0])
    assert n > 0
    code, out, err = cli("detect", "run", fid, "--model", "walkers", "--store", store)
    assert code == 0 and int(out.split()[0]) == n
    with Catalog.open(store) as cat:
        assert model_dir(cat, "walkers") == bg.resolve()
        assert list(registered_models(cat)) == ["walkers"]
        d = StoreDetections(cat).detections("walkers", [fid])
        assert len(d) == n  # the rerun replaced its rows, it did not add to them
        assert set(d.cls) == {"pedestrian"}
    code, _, err = cli("detect", "run", fid, "--model", "cars", "--store", store)
    assert code == 2 and "expected a detection model 'cars' registered" in err
