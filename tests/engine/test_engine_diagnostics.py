"""Diagnostics render file:line:col, the source line, a caret and a hint."""

from __future__ import annotations

import pytest

from skyquery.engine import format_diagnostic, suggest
from skyquery.engine.diagnostics import did_you_mean, source_line
from skyquery.errors import ProgramError

SRC = "cars = ObjectDetection(Video, 'car_model')\nraw = ToMatrx(cars, Count, 64)\n"


def test_format_diagnostic_layout() -> None:
    """The planner's errors look like the parser's: position, line, caret, hint."""
    text = format_diagnostic(
        "parking.sky",
        SRC,
        2,
        7,
        "expected a known operator, found 'ToMatrx'",
        "did you mean 'ToMatrix'?",
    )
    assert text == (
        "parking.sky:2:7: expected a known operator, found 'ToMatrx'\n"
        "  raw = ToMatrx(cars, Count, 64)\n"
        "        ^\n"
        "hint: did you mean 'ToMatrix'?"
    )


def test_format_diagnostic_without_hint_or_position() -> None:
    """No hint gives three lines; line 0 gives the file name and message only."""
    assert format_diagnostic("a.sky", "x = F()\n", 1, 5, "m").split("\n") == [
        "a.sky:1:5: m",
        "  x = F()",
        "      ^",
    ]
    assert str(ProgramError("m", source_name="a.sky", line=0, col=0)) == "a.sky: m"


def test_source_line_handles_crlf_and_out_of_range() -> None:
    """Lines come without their line break; a line past the end is empty."""
    assert source_line("a = F()\r\nb = G(a)\r\n", 1) == "a = F()"
    assert source_line("a = F()\n", 5) == ""


@pytest.mark.parametrize(
    ("name", "candidates", "expected"),
    [
        ("sum", ["Sum", "Max", "Count"], ["Sum"]),
        # ratios: CountNew 0.93, Count 0.83, CountSum 0.67
        ("CountNw", ["Count", "CountNew", "CountSum"], ["CountNew", "Count", "CountSum"]),
        ("ToMatrx", ["ToMatrix", "Thin", "Join"], ["ToMatrix"]),
        ("zzz", ["Sum", "Max"], []),
    ],
)
def test_suggest(name: str, candidates: list[str], expected: list[str]) -> None:
    """Case-insensitive matches come first, then difflib's close matches, best first."""
    assert suggest(name, candidates) == expected


def test_did_you_mean_wording() -> None:
    """One, two or no suggestions read as a short English hint."""
    assert did_you_mean("Sun", ["Sum"]) == "did you mean 'Sum'?"
    assert (
        did_you_mean("CountNw", ["CountNew", "CountSum"])
        == "did you mean 'CountNew' or 'CountSum'?"
    )
    assert did_you_mean("zzz", ["Sum"]) is None
