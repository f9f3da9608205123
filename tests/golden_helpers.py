"""The example projects and the golden-file comparison shared by the golden tests.

Regenerate every golden file with ``SKYQUERY_UPDATE_GOLDEN=1 pytest tests/engine`` and review
the diff before committing.
"""

from __future__ import annotations

import os
from pathlib import Path

from skyquery.engine import Project, parse_project

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "programs"
GOLDEN = Path(__file__).resolve().parent / "engine" / "golden"

# Each example with the project it is resolved in (the programs before it, then itself).
PROJECTS = {
    "parking": ("parking",),
    "pedestrians": ("parking", "pedestrians"),
    "hazards": ("parking", "pedestrians", "hazards"),
    "scheduling": ("parking", "scheduling"),
}


def example_project(name: str) -> Project:
    """The project that the example ``name`` is resolved in (it is the last program)."""
    order = PROJECTS[name]
    return parse_project([(f"{n}.sky", (EXAMPLES / f"{n}.sky").read_text()) for n in order])


def golden_text(filename: str, got: str) -> str:
    """The golden file's text; with ``SKYQUERY_UPDATE_GOLDEN=1`` it is rewritten as ``got``."""
    path = GOLDEN / filename
    if os.environ.get("SKYQUERY_UPDATE_GOLDEN") == "1":
        path.write_text(got)
    return path.read_text()
