"""docs/dsl.md shows real programs and real error messages; docs/operators.md is generated."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from skyquery.engine import parse_project
from skyquery.engine.docs import main as docs_main
from skyquery.engine.docs import operators_markdown
from skyquery.engine.forecast import FORECAST_MODELS
from skyquery.engine.ops.aggregate import AGGREGATE_FUNCS
from skyquery.engine.ops.to_matrix import TOMATRIX_AGGREGATORS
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


def test_operator_reference_is_the_generated_text() -> None:
    """docs/operators.md is exactly what `python -m skyquery.engine.docs` writes."""
    committed = (ROOT / "docs" / "operators.md").read_text(encoding="utf-8")
    assert committed == operators_markdown(), (
        "docs/operators.md differs from the registry: run `python -m skyquery.engine.docs`"
    )


def test_reference_lists_every_row_of_every_table_once() -> None:
    """Each aggregator, Aggregate function and forecasting model has one line, with its doc."""
    text = operators_markdown()
    for table in (TOMATRIX_AGGREGATORS, AGGREGATE_FUNCS, FORECAST_MODELS):
        assert text.count(f"## Table: {table.what}s\n") == 1
        for name, doc in table.entries.items():
            assert f"- `{name}`: {doc}\n" in text


def test_docs_command_writes_the_reference_to_a_path(tmp_path: Path) -> None:
    """`python -m skyquery.engine.docs PATH` writes the generated text to PATH."""
    out = tmp_path / "operators.md"
    assert docs_main([str(out)]) == 0
    assert out.read_text(encoding="utf-8") == operators_markdown()


def test_docs_command_refuses_a_folder_and_writes_nothing(tmp_path: Path) -> None:
    """A folder given as the output file is refused with exit 2 and left empty."""
    assert docs_main([str(tmp_path)]) == 2
    assert list(tmp_path.iterdir()) == []
