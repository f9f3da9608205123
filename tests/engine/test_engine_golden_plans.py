"""The plans (Plan.describe()) of the paper's programs match their golden files.

Regenerate with ``SKYQUERY_UPDATE_GOLDEN=1 pytest tests/engine/test_engine_golden_plans.py``
and review the diff before committing.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from skyquery.engine import parse_project
from skyquery.engine.plan import plan_project

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "programs"
GOLDEN = Path(__file__).resolve().parent / "golden"

# Each example with the project it is planned in (the programs before it, then itself).
PROJECTS = {
    "parking": ("parking",),
    "pedestrians": ("parking", "pedestrians"),
    "hazards": ("parking", "pedestrians", "hazards"),
    "scheduling": ("parking", "scheduling"),
}


def _describe(name: str) -> str:
    order = PROJECTS[name]
    project = parse_project([(f"{n}.sky", (EXAMPLES / f"{n}.sky").read_text()) for n in order])
    return plan_project(project).describe()


@pytest.mark.parametrize("name", sorted(PROJECTS))
def test_golden_plan(name: str) -> None:
    """The planned DAG of each example project equals its golden file."""
    path = GOLDEN / f"{name}.plan.txt"
    got = _describe(name)
    if os.environ.get("SKYQUERY_UPDATE_GOLDEN") == "1":
        path.write_text(got)
    assert path.read_text() == got


def test_pedestrians_share_the_parking_tracks() -> None:
    """The pedestrian project reuses the parking program's car tracks: one ObjectTracking
    of cars, and common sub-expressions appear once."""
    text = _describe("pedestrians")
    assert text.count("ObjectDetection(Video; model='car_model'") == 1
    lines = text.splitlines()
    assert len(lines) == len(set(lines))
