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
from skyquery.pipeline.process import ProcessParams, detect_job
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


def test_min_score_keeps_exactly_the_peaks_scoring_at_least_it(
    flight: tuple[Path, Path, object],
) -> None:
    d, model, table = flight
    every = detect_job(str(d), table, str(model), 8, None)  # type: ignore[arg-type]
    assert len(every["score"]) > 0
    cut = float(np.median(every["score"]))
    kept = detect_job(str(d), table, str(model), 8, None, cut)  # type: ignore[arg-type]
    keep = every["score"] >= cut
    assert 0 < keep.sum() < len(keep)
    for k in ("frame_idx", "score", "xmin_m", "ymin_m", "xmax_m", "ymax_m"):
        np.testing.assert_array_equal(kept[k], every[k][keep], err_msg=k)


@pytest.mark.parametrize("bad", [1.0, -0.1, "0.5"])
def test_a_min_score_outside_0_1_is_refused(bad: object) -> None:
    msg = r"expected the min score of model 'car_model' in \[0, 1\), got"
    with pytest.raises(ParamError, match=msg):
        ProcessParams(min_scores={"car_model": bad})  # type: ignore[dict-item]
