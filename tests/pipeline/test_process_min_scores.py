"""``ProcessParams.min_scores``: a detector's operating point, per model, in ``process``.

Known answer: a peak is kept when it scores at least the minimum, and peak finding does
not depend on the minimum otherwise, so the detections kept at a minimum are exactly the
default run's detections that score at least that much.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skyquery.align.run import align_flight, align_params
from skyquery.errors import ParamError
from skyquery.flight.io import read_flight_dir
from skyquery.pipeline.process import ProcessParams, detect_job, read_part
from skyquery.sim import Route, ScenarioParams, World, WorldParams, run_flight


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, object]:
    """A 3 s pass over the city, its telemetry alignment and the background-subtraction model."""
    from skyquery.detect.baselines import background_model

    root = tmp_path_factory.mktemp("minscore")
    d = root / "f0"
    run_flight(
        World(WorldParams(seed=1)),
        Route(np.array([[-30.0, -10.0], [30.0, -10.0]])),
        ScenarioParams(seed=10, minutes=3.0 / 60.0, fps=5.0, camera_scale=1 / 6,
                       flight_id="f0", start_t=1715695200.0),
        d,
    )  # fmt: skip
    table = align_flight(read_flight_dir(d), "direct", align_params("direct", 0.25)).table
    model = background_model(root / "bg", "car", (4.5, 1.9), 0.3)
    return d, model, table


def _detect(
    flight: tuple[Path, Path, object],
    spill: Path,
    min_score: float | None = None,
    part_frames: int = 256,
    batch: int = 8,
) -> tuple[dict[str, np.ndarray], int]:
    """The job's parts, read back and joined; and how many parts it wrote."""
    d, model, table = flight
    paths = detect_job(str(d), table, str(model), batch, None, min_score, str(spill),  # type: ignore[arg-type]
                       part_frames)  # fmt: skip
    parts = [read_part(p) for p in paths]
    return {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}, len(paths)


def test_min_score_keeps_exactly_the_peaks_scoring_at_least_it(
    flight: tuple[Path, Path, object], tmp_path: Path
) -> None:
    every, _ = _detect(flight, tmp_path / "every")
    assert len(every["score"]) > 0
    cut = float(np.median(every["score"]))
    kept, _ = _detect(flight, tmp_path / "kept", cut)
    keep = every["score"] >= cut
    assert 0 < keep.sum() < len(keep)
    for k in ("frame_idx", "score", "xmin_m", "ymin_m", "xmax_m", "ymax_m"):
        np.testing.assert_array_equal(kept[k], every[k][keep], err_msg=k)


def test_parts_hold_the_same_rows_as_one_part(
    flight: tuple[Path, Path, object], tmp_path: Path
) -> None:
    """15 frames in batches of 2 and parts of at least 4 frames: 4 parts (4, 4, 4, 3
    frames), the same rows, in the same order and with the same types, as one part."""
    whole, n_whole = _detect(flight, tmp_path / "whole")
    split, n_split = _detect(flight, tmp_path / "split", part_frames=4, batch=2)
    assert (n_whole, n_split) == (1, 4)
    assert set(split) == set(whole)
    for k in whole:
        assert split[k].dtype == whole[k].dtype, k
        np.testing.assert_array_equal(split[k], whole[k], err_msg=k)
    assert whole["cls"].dtype == object and set(whole["cls"].tolist()) == {"car"}
    assert whole["polygon_wkb"].shape == (len(whole["score"]), 93)


def test_a_rerun_replaces_an_earlier_attempts_parts(
    flight: tuple[Path, Path, object], tmp_path: Path
) -> None:
    """A killed attempt's parts in the folder are removed before the job writes its own."""
    spill = tmp_path / "spill"
    spill.mkdir()
    (spill / "part-00007.npz").write_bytes(b"left by a killed attempt")
    _, n = _detect(flight, spill, part_frames=4, batch=2)
    assert n == 4
    assert sorted(p.name for p in spill.iterdir()) == [f"part-{k:05d}.npz" for k in range(n)]


@pytest.mark.parametrize("bad", [1.0, -0.1, "0.5"])
def test_a_min_score_outside_0_1_is_refused(bad: object) -> None:
    msg = r"expected the min score of model 'car_model' in \[0, 1\), got"
    with pytest.raises(ParamError, match=msg):
        ProcessParams(min_scores={"car_model": bad})  # type: ignore[dict-item]
