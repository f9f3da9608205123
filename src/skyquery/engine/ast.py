"""The syntax tree of a SkyQuery program: frozen dataclasses, one per construct.

Every node carries a :class:`Span` (1-based line and column of its first character, and the
line and column just past its last character). Spans never take part in ``==``, so two trees
that differ only in where they came from compare equal; that is what the parse/format round
trip relies on.

The parser records what was written and nothing more: positional and keyword arguments stay
apart (``ToMatrix(x, Count, 64)`` and ``ToMatrix(x, func=Count, cell=64)`` are different trees),
and aggregator names keep their spelling (``SUM``). The planner's signature table normalises
both.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from skyquery.errors import ParamError

#: Words that cannot be names.
KEYWORDS: frozenset[str] = frozenset({"and", "or", "not"})
#: Binary matrix-arithmetic operators.
ARITH_OPS: frozenset[str] = frozenset({"+", "-", "*", "/"})
#: Comparison operators.
COMPARE_OPS: frozenset[str] = frozenset({"<", "<=", ">", ">=", "=="})
#: Boolean connectives.
BOOL_OPS: frozenset[str] = frozenset({"and", "or"})
#: Unary operators.
UNARY_OPS: frozenset[str] = frozenset({"-", "not"})

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_TARGET = re.compile(r"[a-z_][A-Za-z0-9_]*\Z")


@dataclass(frozen=True)
class Span:
    """Where a node sits in its source: 1-based ``line``/``col``, end exclusive.

    ``Span(0, 0, 0, 0)`` (:data:`NO_SPAN`) marks a node that was built in code, not parsed.
    """

    line: int
    col: int
    end_line: int
    end_col: int


#: The span of a node that did not come from source text.
NO_SPAN = Span(0, 0, 0, 0)


def _check_ident(name: str, what: str) -> None:
    if not isinstance(name, str) or not _IDENT.match(name) or name in KEYWORDS:
        raise ParamError(f"expected {what} to be an identifier that is not a keyword, got {name!r}")


@dataclass(frozen=True)
class Name:
    """A reference to a dataframe (``cars``), a symbol (``Count``, ``Video``) or a column."""

    id: str
    span: Span = field(default=NO_SPAN, compare=False, kw_only=True)

    def __post_init__(self) -> None:
        _check_ident(self.id, "a name")


@dataclass(frozen=True)
class Number:
    """A numeric literal; ``int`` when written without a point or exponent, else ``float``."""

    value: int | float
    span: Span = field(default=NO_SPAN, compare=False, kw_only=True)

    def __post_init__(self) -> None:
        v = self.value
        bad_type = isinstance(v, bool) or not isinstance(v, int | float)
        if bad_type or not 0 <= v < math.inf or math.copysign(1, v) < 0:
            raise ParamError(f"expected a finite non-negative int or float literal, got {v!r}")


@dataclass(frozen=True)
class String:
    """A string literal (the decoded text, without quotes)."""

    value: str
    span: Span = field(default=NO_SPAN, compare=False, kw_only=True)

    def __post_init__(self) -> None:
        if not isinstance(self.value, str):
            raise ParamError(f"expected a str value for a String node, got {self.value!r}")


@dataclass(frozen=True)
class BinOp:
    """Matrix arithmetic: ``left op right`` with ``op`` one of ``+ - * /``."""

    op: str
    left: Expr
    right: Expr
    span: Span = field(default=NO_SPAN, compare=False, kw_only=True)

    def __post_init__(self) -> None:
        if self.op not in ARITH_OPS:
            raise ParamError(f"expected a BinOp operator in {sorted(ARITH_OPS)}, got {self.op!r}")


@dataclass(frozen=True)
class Compare:
    """A comparison ``left op right`` with ``op`` one of ``< <= > >= ==`` (never chained)."""

    op: str
    left: Expr
    right: Expr
    span: Span = field(default=NO_SPAN, compare=False, kw_only=True)

    def __post_init__(self) -> None:
        if self.op not in COMPARE_OPS:
            raise ParamError(
                f"expected a Compare operator in {sorted(COMPARE_OPS)}, got {self.op!r}"
            )


@dataclass(frozen=True)
class BoolOp:
    """``left and right`` or ``left or right``."""

    op: str
    left: Expr
    right: Expr
    span: Span = field(default=NO_SPAN, compare=False, kw_only=True)

    def __post_init__(self) -> None:
        if self.op not in BOOL_OPS:
            raise ParamError(f"expected a BoolOp operator in {sorted(BOOL_OPS)}, got {self.op!r}")


@dataclass(frozen=True)
class Unary:
    """``-operand`` (negation) or ``not operand``."""

    op: str
    operand: Expr
    span: Span = field(default=NO_SPAN, compare=False, kw_only=True)

    def __post_init__(self) -> None:
        if self.op not in UNARY_OPS:
            raise ParamError(f"expected a Unary operator in {sorted(UNARY_OPS)}, got {self.op!r}")


@dataclass(frozen=True)
class Call:
    """An operator application ``Func(arg, ..., key=value, ...)``.

    ``keyword_spans`` holds the span of each keyword's name, parallel to ``kwargs``.
    """

    func: str
    args: tuple[Expr, ...] = ()
    kwargs: tuple[tuple[str, Expr], ...] = ()
    span: Span = field(default=NO_SPAN, compare=False, kw_only=True)
    keyword_spans: tuple[Span, ...] = field(default=(), compare=False, kw_only=True)

    def __post_init__(self) -> None:
        _check_ident(self.func, "an operator name")
        keys = [k for k, _ in self.kwargs]
        for k in keys:
            _check_ident(k, "a keyword argument name")
        if len(set(keys)) != len(keys):
            raise ParamError(f"expected distinct keyword arguments to {self.func}, got {keys}")


#: Any expression node.
Expr = Name | Number | String | BinOp | Compare | BoolOp | Unary | Call


@dataclass(frozen=True)
class Assign:
    """``target[, target...] = value``; each target is a dataframe name.

    ``target_spans`` holds the span of each target, parallel to ``targets``.
    """

    targets: tuple[str, ...]
    value: Expr
    span: Span = field(default=NO_SPAN, compare=False, kw_only=True)
    target_spans: tuple[Span, ...] = field(default=(), compare=False, kw_only=True)

    def __post_init__(self) -> None:
        if not self.targets:
            raise ParamError("expected at least one assignment target, got none")
        for t in self.targets:
            if not isinstance(t, str) or not _TARGET.match(t) or t in KEYWORDS:
                raise ParamError(
                    f"expected a dataframe name starting with a lowercase letter or '_', got {t!r}"
                )
        if len(set(self.targets)) != len(self.targets):
            raise ParamError(f"expected distinct assignment targets, got {list(self.targets)}")


@dataclass(frozen=True)
class Program:
    """One source file: its statements in order, and the name it is reported under."""

    statements: tuple[Assign, ...]
    source_name: str = "<string>"


#: Any node of the tree.
Node = Program | Assign | Expr


def children(node: Expr) -> tuple[Expr, ...]:
    """The sub-expressions of ``node``, in source order.

    Parameters
    ----------
    node
        Any expression node.

    Returns
    -------
    tuple of Expr
        Empty for literals and names.

    Examples
    --------
    >>> children(BinOp("*", Name("a"), Number(2)))
    (Name(id='a'), Number(value=2))
    """
    if isinstance(node, BinOp | Compare | BoolOp):
        return (node.left, node.right)
    if isinstance(node, Unary):
        return (node.operand,)
    if isinstance(node, Call):
        return (*node.args, *(v for _, v in node.kwargs))
    return ()
