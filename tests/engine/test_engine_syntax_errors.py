"""Every kind of syntax error gives a readable message with the caret at the fault."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from skyquery.engine import parse_program
from skyquery.errors import ProgramSyntaxError

# (source, expected message, line, caret column, expected hint or None)
CASES = [
    # unexpected token after an argument
    (
        "stopped = Select(car_traj, displacement x 3)",
        "expected ')' or ',' after argument, found 'x'",
        1,
        41,
        None,
    ),
    # unclosed parenthesis
    (
        "x = F(a, b\n",
        "expected ')' or ',' after argument, found end of line",
        1,
        11,
        "the '(' at 1:6 is never closed",
    ),
    (
        "x = (a + b",
        "expected ')' after expression, found end of line",
        1,
        11,
        "the '(' at 1:5 is never closed",
    ),
    # missing '='
    (
        "cars ObjectDetection(Video, 'car_model')",
        "expected '=' after the assigned name 'cars', found 'ObjectDetection'",
        1,
        6,
        None,
    ),
    # unterminated string (caret under the opening quote)
    (
        "m = Import('crosswalks.png)",
        "expected a closing ' to end the string, found end of line",
        1,
        12,
        "a string ends on the line where it starts",
    ),
    (
        'm = Import("a.png)',
        'expected a closing " to end the string, found end of line',
        1,
        12,
        "a string ends on the line where it starts",
    ),
    # statement start
    ("(x) = 3", "expected a statement such as 'name = Operator(...)', found '('", 1, 1, None),
    ("x = 1\n= 3", "expected a statement such as 'name = Operator(...)', found '='", 2, 1, None),
    # missing operands
    ("x = ", "expected an expression after '=', found end of line", 1, 4, None),
    ("x = a +", "expected an expression after '+', found end of line", 1, 8, None),
    ("x = not", "expected an expression after 'not', found end of line", 1, 8, None),
    ("x = (*)", "expected an expression after '(', found '*'", 1, 6, None),
    ("x = F(,)", "expected an argument or ')' after '(', found ','", 1, 7, None),
    ("x = F(a,)", "expected an argument after ',', found ')'", 1, 9, None),
    ("x = F(k=)", "expected an expression after '=', found ')'", 1, 9, None),
    ("x, = F()", "expected a dataframe name after ',', found '='", 1, 4, None),
    # trailing junk and stray parens
    (
        "x = F(a) G",
        "expected an operator or end of line after the expression, found 'G'",
        1,
        10,
        None,
    ),
    (
        "x = 3 3",
        "expected an operator or end of line after the expression, found number 3",
        1,
        7,
        None,
    ),
    (
        "x = F(a))",
        "expected an operator or end of line after the expression, found ')'",
        1,
        9,
        "this ')' has no matching '('",
    ),
    (
        "x = a = b",
        "expected an operator or end of line after the expression, found '='",
        1,
        7,
        "'=' assigns; write '==' to compare",
    ),
    ("x = (a 'b')", "expected ')' after expression, found string 'b'", 1, 8, None),
    # chained comparison
    (
        "x = Select(t, 1 < d < 9)",
        "expected 'and' or 'or' between two comparisons, found '<'",
        1,
        21,
        "comparisons do not chain; write 'a < b and b < c'",
    ),
    # characters and literals
    (
        "x = a $ b",
        "expected a name, number, string, operator or comment, found character '$'",
        1,
        7,
        None,
    ),
    (
        "x = a != b",
        "expected a comparison among < <= > >= ==, found '!='",
        1,
        7,
        "write 'not (a == b)'",
    ),
    (
        r"m = Import('C:\data')",
        r"expected an escape among \\ \' \" \n \r \t in a string, found '\d'",
        1,
        15,
        None,
    ),
    ("x = 1e999", "expected a finite number, found '1e999'", 1, 5, None),
    # targets and keywords
    (
        "Cars = ObjectDetection(Video, 'car_model')",
        "expected a dataframe name starting with a lowercase letter or '_', found 'Cars'",
        1,
        1,
        "capitalised names are operators and symbols such as Video or Count",
    ),
    ("a, a = F()", "expected distinct names left of '=', found 'a' twice", 1, 4, None),
    ("and = F()", "expected a statement such as 'name = Operator(...)', found 'and'", 1, 1, None),
    (
        "r = ToMatrix(x, func=Count, func=Sum)",
        "expected each keyword once in a call to ToMatrix, found 'func' twice",
        1,
        29,
        None,
    ),
    (
        "r = ToMatrix(x, func=Count, 64)",
        "expected only keyword arguments after func=..., found a positional argument",
        1,
        29,
        None,
    ),
    # nesting limit
    (
        "x = " + "(" * 101 + "a" + ")" * 101,
        "expected at most 100 nested parentheses, found more",
        1,
        105,
        None,
    ),
    (
        "x = " + "-" * 120 + "a",
        "expected an expression nested at most 100 levels deep, found a deeper one",
        1,
        105,
        None,
    ),
]


@pytest.mark.parametrize(("src", "message", "line", "col", "hint"), CASES)
def test_syntax_error_message_and_caret(
    src: str, message: str, line: int, col: int, hint: str | None
) -> None:
    """The error says what was expected and found, at the right line and caret column."""
    with pytest.raises(ProgramSyntaxError, match=re.escape(message)) as info:
        parse_program(src, "t.sky")
    e = info.value
    assert (e.message, e.line, e.col, e.hint) == (message, line, col, hint)
    shown = str(e).split("\n")
    assert shown[0] == f"t.sky:{line}:{col}: {message}"
    assert shown[1] == "  " + src.split("\n")[line - 1]
    assert shown[2] == "  " + " " * (col - 1) + "^"
    assert shown[3:] == ([f"hint: {hint}"] if hint else [])


def test_syntax_error_is_a_syntax_error(test_data: Path) -> None:
    """ProgramSyntaxError is also a builtin SyntaxError with filename, lineno and offset."""
    path = test_data / "program_unclosed_paren.sky"
    with pytest.raises(SyntaxError) as info:
        parse_program(path.read_text(), path.name)
    e = info.value
    assert (e.filename, e.lineno, e.offset) == ("program_unclosed_paren.sky", 1, 42)
    assert e.text == "cars = ObjectDetection(Video, 'car_model'"


def test_caret_follows_tabs() -> None:
    """A tab before the fault is copied into the caret line so the caret stays aligned."""
    with pytest.raises(ProgramSyntaxError) as info:
        parse_program("x =\tF(a b)")
    assert str(info.value).split("\n")[2] == "  " + "   \t    ^"
