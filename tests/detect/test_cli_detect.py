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


def _stored_flight(sim_flight: Path, tmp_path: Path) -> tuple[Path, str, Path]:
    """A store holding the flight with its true poses, and a registered background model."""
    from skyquery.align.frames_table import FramesTable
    from skyquery.detect.data import true_cameras
    from skyquery.flight.io import read_flight_dir
    from skyquery.store import Catalog, ingest_flight_dir
    from skyquery.store.models import register_model

    store = tmp_path / "p.duckdb"
    fd = read_flight_dir(sim_flight)
    cams = true_cameras(sim_flight, fd.flight.camera)
    fi = np.array(sorted(cams), dtype=np.int64)
    bg = background_model(tmp_path / "bg", "pedestrian", (0.6, 0.6), 0.3)
    with Catalog.open(store) as cat:
        ingest_flight_dir(cat, sim_flight)
        cat.put_frames(fd.flight.id, FramesTable(
            frame_idx=fi, t=fd.flight.start_t + fi / fd.flight.fps,
            H_img_to_world=np.stack([cams[int(f)].H_img_to_world() for f in fi]),
        ))  # fmt: skip
        register_model(cat, "walkers", bg, "pedestrian")
    return store, fd.flight.id, bg


def test_run_streams_in_chunks_the_same_rows(  # type: ignore[no-untyped-def]
    cli, sim_flight: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Written every 16 frames, the stored rows are the rows of one detect_flight call, and
    --min-score drops the rows below it."""
    import skyquery.cli.detect as cli_detect
    from skyquery.detect.infer import PeakParams, detect_flight, load_detector
    from skyquery.flight.io import read_flight_dir
    from skyquery.store import Catalog

    store, fid, bg = _stored_flight(sim_flight, tmp_path)
    monkeypatch.setattr(cli_detect, "WRITE_EVERY_FRAMES", 16)
    code, out, err = cli("detect", "run", fid, "--model", "walkers", "--store", store,
                         "--batch", "4")  # fmt: skip
    assert code == 0, err
    with Catalog.open(store) as cat:
        frames = cat.get_frames(fid)
        got = cat.get_detections(fid)
    ref = detect_flight(read_flight_dir(sim_flight), frames,
                        load_detector(bg, peaks=PeakParams(min_score=0.05)))  # fmt: skip
    assert len(frames) > 16 * 3  # several writes
    assert int(out.split()[0]) == len(ref["score"]) == len(got["score"])
    o = np.lexsort((ref["xmin_m"], ref["frame_idx"]))
    g = np.lexsort((got["xmin_m"], got["frame_idx"]))
    np.testing.assert_array_equal(got["frame_idx"][g], ref["frame_idx"][o])
    np.testing.assert_allclose(got["score"][g], ref["score"][o], rtol=1e-6)
    np.testing.assert_allclose(got["xmax_m"][g], ref["xmax_m"][o])
    # The polygon comes back as the box: its bounds are the stored bounds.
    import shapely

    np.testing.assert_allclose(shapely.bounds(got["polygon"][g])[:, 0], ref["xmin_m"][o])
    code, out, err = cli("detect", "run", fid, "--model", "walkers", "--store", store,
                         "--min-score", "0.5")  # fmt: skip
    assert code == 0, err
    assert int(out.split()[0]) == int((ref["score"] >= 0.5).sum())


def test_run_that_fails_midway_keeps_the_earlier_rows(  # type: ignore[no-untyped-def]
    cli, sim_flight: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run that dies after writing some chunks leaves the model's earlier rows as they were."""
    import skyquery.cli.detect as cli_detect
    import skyquery.detect.infer as infer
    from skyquery.store import Catalog

    store, fid, _ = _stored_flight(sim_flight, tmp_path)
    code, out, err = cli("detect", "run", fid, "--model", "walkers", "--store", store)
    assert code == 0, err
    n = int(out.split()[0])
    real = infer.iter_detect_flight

    def dies(*a, **k):  # type: ignore[no-untyped-def]
        for i, part in enumerate(real(*a, **k)):
            if i == 10:
                raise infer.ParamError("expected a decodable frame, got a corrupt one")
            yield part

    monkeypatch.setattr(infer, "iter_detect_flight", dies)
    monkeypatch.setattr(cli_detect, "WRITE_EVERY_FRAMES", 8)
    code, _, err = cli("detect", "run", fid, "--model", "walkers", "--store", store,
                       "--batch", "2")  # fmt: skip
    assert code == 2 and "corrupt" in err
    with Catalog.open(store) as cat:
        assert len(cat.get_detections(fid)["score"]) == n
