"""The example programs' trees and name resolution match the golden dumps.

Regenerate the dumps with ``SKYQUERY_UPDATE_GOLDEN=1 pytest tests/engine/test_engine_golden.py``
and review the diff before committing.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from skyquery.engine import dump_names, dump_program, parse_project

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "programs"
GOLDEN = Path(__file__).resolve().parent / "golden"

# Each example with the project it is resolved in (the programs before it, then itself).
PROJECTS = {
    "parking": ("parking",),
    "pedestrians": ("parking", "pedestrians"),
    "hazards": ("parking", "pedestrians", "hazards"),
    "scheduling": ("parking", "scheduling"),
}


def _dump(name: str) -> str:
    order = PROJECTS[name]
    project = parse_project([(f"{n}.sky", (EXAMPLES / f"{n}.sky").read_text()) for n in order])
    index = len(order) - 1
    return dump_program(project.programs[index]) + "\n" + dump_names(project, index)


@pytest.mark.parametrize("name", sorted(PROJECTS))
def test_golden_tree(name: str) -> None:
    """The AST dump and the name resolution of each example equal its golden file."""
    path = GOLDEN / f"{name}.tree.txt"
    got = _dump(name)
    if os.environ.get("SKYQUERY_UPDATE_GOLDEN") == "1":
        path.write_text(got)
    assert path.read_text() == got
