"""The example programs' trees and name resolution match the golden dumps.

Regenerate the dumps with ``SKYQUERY_UPDATE_GOLDEN=1 pytest tests/engine/test_engine_golden.py``
and review the diff before committing.
"""

from __future__ import annotations

import pytest

from golden_helpers import PROJECTS, example_project, golden_text
from skyquery.engine import dump_names, dump_program


def _dump(name: str) -> str:
    project = example_project(name)
    index = len(PROJECTS[name]) - 1
    return dump_program(project.programs[index]) + "\n" + dump_names(project, index)


@pytest.mark.parametrize("name", sorted(PROJECTS))
def test_golden_tree(name: str) -> None:
    """The AST dump and the name resolution of each example equal its golden file."""
    got = _dump(name)
    assert golden_text(f"{name}.tree.txt", got) == got
