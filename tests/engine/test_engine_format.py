"""Canonical formatting round-trips through the parser; no input escapes as a non-DSL error."""

from __future__ import annotations

from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from skyquery.engine import ast, dump_program, format_expr, format_program, parse_program
from skyquery.engine.project import parse_project
from skyquery.errors import ProgramError

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "programs"
SETTINGS = settings(max_examples=200, deadline=None, derandomize=True, database=None)

_ident = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,6}", fullmatch=True).filter(
    lambda s: s not in ast.KEYWORDS
)
_target = st.from_regex(r"[a-z_][a-z0-9_]{0,6}", fullmatch=True).filter(
    lambda s: s not in ast.KEYWORDS
)
_number = st.integers(0, 10**12) | st.floats(
    min_value=0.0, allow_nan=False, allow_infinity=False
).filter(lambda f: str(f)[0] != "-")
_leaf = st.one_of(
    _ident.map(ast.Name),
    _number.map(ast.Number),
    st.text(st.characters(exclude_categories=("Cs",)), max_size=8).map(ast.String),
)


def _extend(sub: st.SearchStrategy[ast.Expr]) -> st.SearchStrategy[ast.Expr]:
    kwargs = st.lists(st.tuples(_ident, sub), max_size=2, unique_by=lambda kv: kv[0])
    return st.one_of(
        st.builds(ast.BinOp, st.sampled_from(sorted(ast.ARITH_OPS)), sub, sub),
        st.builds(ast.Compare, st.sampled_from(sorted(ast.COMPARE_OPS)), sub, sub),
        st.builds(ast.BoolOp, st.sampled_from(sorted(ast.BOOL_OPS)), sub, sub),
        st.builds(ast.Unary, st.sampled_from(sorted(ast.UNARY_OPS)), sub),
        st.builds(
            ast.Call,
            _ident,
            st.lists(sub, max_size=3).map(tuple),
            kwargs.map(tuple),
        ),
    )


_expr = st.recursive(_leaf, _extend, max_leaves=12)
_assign = st.builds(
    ast.Assign, st.lists(_target, min_size=1, max_size=3, unique=True).map(tuple), _expr
)
_program = st.builds(ast.Program, st.lists(_assign, max_size=4).map(tuple), st.just("p.sky"))


@SETTINGS
@given(_program)
def test_parse_of_format_is_identity(program: ast.Program) -> None:
    """parse(format(ast)) == ast for generated trees, int/float kinds included."""
    text = format_program(program)
    back = parse_program(text, "p.sky")
    assert back == program
    assert dump_program(back, spans=False) == dump_program(program, spans=False)


@SETTINGS
@given(_program)
def test_format_is_a_fixed_point(program: ast.Program) -> None:
    """Formatting the parse of formatted text gives the same text."""
    once = format_program(program)
    assert format_program(parse_program(once)) == once


def test_paper_programs_are_canonical() -> None:
    """The paper's parking, pedestrian and hazard programs are already in canonical form."""
    for name in ("parking", "pedestrians", "hazards"):
        text = (EXAMPLES / f"{name}.sky").read_text()
        assert format_program(parse_program(text)) == text


def test_scheduling_program_canonical_text() -> None:
    """`duration>120` and `capacities/2` gain spaces; nothing else changes."""
    text = (EXAMPLES / "scheduling.sky").read_text()
    assert format_program(parse_program(text)).splitlines() == [
        "parked = Select(Merge(stopped), duration > 120)",
        "counts = ToMatrix(parked, Count)",
        "capacities = Aggregate(counts, Max)",
        "open = counts > capacities / 2",
        "new = ToMatrix(parked, CountNew)",
        "total = Aggregate(new, Sum)",
    ]


def test_formatter_adds_only_needed_parentheses() -> None:
    """Parentheses appear exactly where precedence or associativity needs them."""
    n = ast.Name
    cases = {
        "a - (b - c)": ast.BinOp("-", n("a"), ast.BinOp("-", n("b"), n("c"))),
        "a - b - c": ast.BinOp("-", ast.BinOp("-", n("a"), n("b")), n("c")),
        "(a < b) < c": ast.Compare("<", ast.Compare("<", n("a"), n("b")), n("c")),
        "-(a * b)": ast.Unary("-", ast.BinOp("*", n("a"), n("b"))),
        "not a < b": ast.Unary("not", ast.Compare("<", n("a"), n("b"))),
        "(not a) + b": ast.BinOp("+", ast.Unary("not", n("a")), n("b")),
        "a and (b or c)": ast.BoolOp("and", n("a"), ast.BoolOp("or", n("b"), n("c"))),
        "F(a, func=Sum)": ast.Call("F", (n("a"),), (("func", n("Sum")),)),
        r"'it\'s\n'": ast.String("it's\n"),
        "1e-05": ast.Number(1e-05),
    }
    for text, tree in cases.items():
        assert format_expr(tree) == text


_dsl_chars = st.sampled_from(list("abcXY_019.e'\"\\#()=,<>+-*/!$ \t\n") + ["and", "or", "not"])


@SETTINGS
@given(st.lists(_dsl_chars, max_size=40).map("".join) | st.text(max_size=40))
def test_garbage_raises_only_program_errors(text: str) -> None:
    """Arbitrary text either parses or raises a ProgramError with a located message."""
    try:
        parse_project([("g.sky", text)])
    except ProgramError as e:
        assert str(e).startswith("g.sky:")
        assert e.line >= 1
        assert e.col >= 1


@SETTINGS
@given(_program, st.data())
def test_damaged_programs_raise_only_program_errors(
    program: ast.Program, data: st.DataObject
) -> None:
    """Deleting or inserting one character in a valid program never leaks a non-DSL error."""
    text = format_program(program)
    i = data.draw(st.integers(0, len(text)))
    if data.draw(st.booleans()) and text:
        text = text[:i] + text[i + 1 :]
    else:
        text = text[:i] + data.draw(_dsl_chars) + text[i:]
    try:
        parse_program(text, "d.sky")
    except ProgramError as e:
        assert str(e).startswith("d.sky:")
