"""The parser builds the trees the paper's programs mean, with spans."""

from __future__ import annotations

from pathlib import Path

import pytest

from skyquery.engine import ast, parse_program
from skyquery.engine.ast import BinOp, BoolOp, Call, Compare, Name, Number, String, Unary
from skyquery.errors import ParamError

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "programs"


def value(src: str) -> ast.Expr:
    """The right-hand side of a one-statement program."""
    (stmt,) = parse_program(src).statements
    return stmt.value


def test_parking_program_shape() -> None:
    """The parking program has 9 statements with the targets and operators of the paper."""
    prog = parse_program((EXAMPLES / "parking.sky").read_text(), "parking.sky")
    assert [s.targets for s in prog.statements] == [
        ("cars",),
        ("car_traj",),
        ("stopped",),
        ("parked",),
        ("raw",),
        ("spots_bin",),
        ("spots",),
        ("rates", "counts"),
        ("priorities",),
    ]
    assert prog.statements[4].value == Call("ToMatrix", (Name("parked"), Name("Count"), Number(64)))
    assert prog.statements[5].value == Compare(
        ">", Call("Aggregate", (Name("raw"), Name("Sum"))), Number(0)
    )


def test_keyword_and_positional_are_recorded_as_written() -> None:
    """`ToMatrix(x, Count, 64)` keeps positionals; `func=Count, cell=64` keeps keywords."""
    assert value("r = ToMatrix(x, Count, 64)") == Call(
        "ToMatrix", (Name("x"), Name("Count"), Number(64))
    )
    kw = value("r = ToMatrix(x, func=Count, cell=64)")
    assert kw == Call("ToMatrix", (Name("x"),), (("func", Name("Count")), ("cell", Number(64))))
    assert isinstance(kw, Call)
    assert kw.keyword_spans == (ast.Span(1, 17, 1, 21), ast.Span(1, 29, 1, 33))


def test_aggregator_spelling_is_kept() -> None:
    """`SUM` stays `SUM`; case folding is the signature table's job."""
    assert value("a = Aggregate(new, func=SUM)") == Call(
        "Aggregate", (Name("new"),), (("func", Name("SUM")),)
    )


@pytest.mark.parametrize(
    ("src", "tree"),
    [
        ("x = a + b * c", BinOp("+", Name("a"), BinOp("*", Name("b"), Name("c")))),
        ("x = a - b - c", BinOp("-", BinOp("-", Name("a"), Name("b")), Name("c"))),
        ("x = a / b * c", BinOp("*", BinOp("/", Name("a"), Name("b")), Name("c"))),
        ("x = c > k / 2", Compare(">", Name("c"), BinOp("/", Name("k"), Number(2)))),
        (
            "x = a < 1 or b > 2 and c == 3",
            BoolOp(
                "or",
                Compare("<", Name("a"), Number(1)),
                BoolOp(
                    "and", Compare(">", Name("b"), Number(2)), Compare("==", Name("c"), Number(3))
                ),
            ),
        ),
        (
            "x = (a or b) and c",
            BoolOp("and", BoolOp("or", Name("a"), Name("b")), Name("c")),
        ),
        ("x = not a <= 1", Unary("not", Compare("<=", Name("a"), Number(1)))),
        ("x = -a * b", BinOp("*", Unary("-", Name("a")), Name("b"))),
        ("x = a >= -1", Compare(">=", Name("a"), Unary("-", Number(1)))),
        ("x = r * (1 - w)", BinOp("*", Name("r"), BinOp("-", Number(1), Name("w")))),
    ],
)
def test_precedence(src: str, tree: ast.Expr) -> None:
    """Arithmetic binds tighter than comparisons, which bind tighter than and, then or."""
    assert value(src) == tree


@pytest.mark.parametrize(
    ("src", "number"),
    [("3", 3), ("120", 120), ("0.5", 0.5), (".5", 0.5), ("3.", 3.0), ("1e3", 1000.0)],
)
def test_numbers_keep_int_or_float(src: str, number: float) -> None:
    """A literal without point or exponent is an int; any other is a float."""
    got = value(f"x = {src}")
    assert isinstance(got, Number)
    assert got.value == number
    assert type(got.value) is type(number)


@pytest.mark.parametrize(
    ("src", "text"),
    [
        ("'car_model'", "car_model"),
        ('"car_model"', "car_model"),
        (r"'it\'s'", "it's"),
        ('"say \\"hi\\""', 'say "hi"'),
        (r"'a\\b\tc\n'", "a\\b\tc\n"),
        ("'a # not a comment'", "a # not a comment"),
    ],
)
def test_strings_in_both_quote_styles(src: str, text: str) -> None:
    """Strings take either quote and the escapes \\\\ \\' \\" \\n \\r \\t."""
    assert value(f"m = Import({src})") == Call("Import", (String(text),))


def test_comments_blank_lines_and_missing_final_newline(test_data: Path) -> None:
    """Comments and blank lines are skipped; spans count the real lines."""
    prog = parse_program((test_data / "program_comments_and_quotes.sky").read_text())
    assert [s.targets for s in prog.statements] == [("cars",), ("traj",)]
    assert prog.statements[0].span == ast.Span(3, 1, 3, 43)
    assert prog.statements[1].span == ast.Span(6, 1, 6, 28)
    assert parse_program("x = F(a)").statements == parse_program("x = F(a)\n").statements


def test_spans_of_nested_nodes() -> None:
    """Each node's span covers its text: 1-based columns, end exclusive, parens outside."""
    (stmt,) = parse_program("parked = Select(Merge(stopped), duration > 120)").statements
    call = stmt.value
    assert isinstance(call, Call)
    assert call.span == ast.Span(1, 10, 1, 48)
    assert call.args[0].span == ast.Span(1, 17, 1, 31)
    assert call.args[1].span == ast.Span(1, 33, 1, 47)
    assert stmt.target_spans == (ast.Span(1, 1, 1, 7),)
    paren = value("x = (a + b) * c")
    assert isinstance(paren, BinOp)
    assert paren.span == ast.Span(1, 5, 1, 16)
    assert paren.left.span == ast.Span(1, 6, 1, 11)


def test_multiple_assignment_and_empty_program() -> None:
    """`a, b = Op(...)` gives two targets; an empty or comment-only text has no statements."""
    (stmt,) = parse_program("rates, counts = ForecastRates(raw, SimpleGaussian)").statements
    assert stmt.targets == ("rates", "counts")
    assert parse_program("").statements == ()
    assert parse_program("# nothing\n\n").statements == ()


def test_spans_do_not_take_part_in_equality() -> None:
    """Two trees that differ only in spans compare equal."""
    assert parse_program("x = F(a)") == parse_program("\n\nx   =   F( a )  # c")


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: Name("and"), "expected a name to be an identifier that is not a keyword"),
        (lambda: Number(-1), "expected a finite non-negative int or float literal, got -1"),
        (lambda: BinOp("%", Name("a"), Name("b")), r"expected a BinOp operator .* got '%'"),
        (lambda: ast.Assign(("Cars",), Name("a")), "starting with a lowercase letter"),
        (lambda: ast.Assign(("a", "a"), Name("b")), "expected distinct assignment targets"),
        (
            lambda: Call("F", (), (("k", Number(1)), ("k", Number(2)))),
            "expected distinct keyword arguments to F",
        ),
    ],
)
def test_nodes_validate_their_fields(build: object, match: str) -> None:
    """Building a node in code with a field the grammar cannot produce fails with ParamError."""
    with pytest.raises(ParamError, match=match):
        build()  # type: ignore[operator]
