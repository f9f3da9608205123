"""The plans (Plan.describe()) of the paper's programs match their golden files.

Regenerate with ``SKYQUERY_UPDATE_GOLDEN=1 pytest tests/engine/test_engine_golden_plans.py``
and review the diff before committing.
"""

from __future__ import annotations

import pytest

from golden_helpers import PROJECTS, example_project, golden_text
from skyquery.engine.plan import plan_project


def _describe(name: str) -> str:
    return plan_project(example_project(name)).describe()


@pytest.mark.parametrize("name", sorted(PROJECTS))
def test_golden_plan(name: str) -> None:
    """The planned DAG of each example project equals its golden file."""
    got = _describe(name)
    assert golden_text(f"{name}.plan.txt", got) == got


def test_pedestrians_share_the_parking_tracks() -> None:
    """The pedestrian project reuses the parking program's car tracks: one ObjectTracking
    of cars, and common sub-expressions appear once."""
    text = _describe("pedestrians")
    assert text.count("ObjectDetection(Video; model='car_model'") == 1
    lines = text.splitlines()
    assert len(lines) == len(set(lines))
