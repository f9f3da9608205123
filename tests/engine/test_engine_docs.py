"""docs/dsl.md shows real programs and real error messages."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from skyquery.engine import parse_project
from skyquery.errors import ProgramError

ROOT = Path(__file__).resolve().parents[2]
BLOCKS = re.findall(r"```\n(.*?)```", (ROOT / "docs" / "dsl.md").read_text(), flags=re.S)


def test_first_example_is_the_parking_program() -> None:
    """The opening example is exactly examples/programs/parking.sky."""
    assert BLOCKS[0] == (ROOT / "examples" / "programs" / "parking.sky").read_text()


@pytest.mark.parametrize("block", [b for b in BLOCKS if b.split(":")[0].endswith(".sky")])
def test_error_examples_are_what_the_parser_says(block: str) -> None:
    """Each error shown in the docs is the text that the parser really produces."""
    name = block.split(":")[0]
    at_line = int(block.split(":")[1])
    faulty = block.split("\n")[1][2:]
    # Put the faulty line at its documented line number, after lines that define car_traj
    # (parking) or nothing at all (pedestrians, whose error is that car_traj is undefined).
    filler = "car_traj = F(Video)\n" if name == "parking.sky" else "\n"
    sources = [(name, filler * (at_line - 1) + faulty)]
    with pytest.raises(ProgramError) as info:
        parse_project(sources)
    assert str(info.value).split("\n")[:3] == block.split("\n")[:3]
