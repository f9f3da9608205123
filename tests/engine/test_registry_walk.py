"""Every registered operator has a docstring, a docs/operators.md entry and a test."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from skyquery.engine.dataframes import Matrix
from skyquery.engine.operators import operators
from skyquery.engine.registry import NoParams, Operator, operator
from skyquery.errors import ParamError

ROOT = Path(__file__).resolve().parents[2]
DOCS = (ROOT / "docs" / "operators.md").read_text(encoding="utf-8")
OP_TESTS = "\n".join(
    p.read_text(encoding="utf-8") for p in (ROOT / "tests" / "engine").glob("test_ops_*.py")
)
NAMES = sorted(operators())


def test_the_paper_operators_are_registered() -> None:
    """Every operator of the paper (and the matrix arithmetic node) is in the registry."""
    assert set(NAMES) >= {
        "ObjectDetection", "ObjectTracking", "Select", "Merge", "ToMatrix", "Join",
        "Aggregate", "Thin", "Import", "ConstRates", "TTLRates", "ForecastRates", "Arithmetic",
    }  # fmt: skip


@pytest.mark.parametrize("name", NAMES)
def test_operator_is_documented_and_tested(name: str) -> None:
    """The operator has a docstring with an example, a reference section and a test."""
    cls = operators()[name]
    assert cls.__doc__
    assert "Example" in cls.__doc__ or "e.g." in cls.__doc__
    assert re.search(rf"^## {name}$", DOCS, flags=re.M), f"no '## {name}' in docs/operators.md"
    assert re.search(rf"\b{name}\(", OP_TESTS), f"no test calls {name}("
    assert cls.signature() in DOCS


def test_duplicate_operator_name_fails() -> None:
    """Registering a second class under a taken name raises at definition time."""
    with pytest.raises(ParamError, match="expected one operator named 'Thin'"):

        @operator("Thin")
        class Thin2(Operator[NoParams]):
            """Another Thin."""

            inputs = (Matrix,)
            output = Matrix
