"""Families of small variants, as tables: the extension points' tables, comparisons, arithmetic.

An operator parameter that names a variant (``ToMatrix(x, Count)``, ``Aggregate(m, SUM)``,
``ForecastRates(m, SimpleGaussian)``) is looked up case-insensitively in a
:class:`SymbolTable`: a declared table of :class:`Entry` rows (name, implementation, one-line
doc), each table beside the code its rows name (``ops/to_matrix.py``, ``ops/aggregate.py``,
``forecast/models.py``). The planner's checks and suggestions, the ``*Params`` checks, the
operator's dispatch and ``docs/operators.md`` all read the same rows, so adding a variant is
one new function (or file) plus one row. Predicates (``displacement < 3 and duration > 5``)
become :class:`Comparison` / :class:`Logical` / :class:`Negation` trees and are evaluated
column-wise with :data:`COMPARISONS`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Generic, TypeVar

import numpy as np
import numpy.typing as npt

from skyquery.errors import ParamError

T = TypeVar("T")


@dataclass(frozen=True)
class Entry(Generic[T]):
    """One row of a :class:`SymbolTable`: the DSL name, what it stands for, a one-line doc."""

    name: str
    value: T
    doc: str


@dataclass(frozen=True)
class SymbolTable(Generic[T]):
    """Named variants, declared as rows and looked up without regard to case.

    Two rows whose names differ only in case, or a row without a doc, fail when the table
    is built (at import).

    Examples
    --------
    >>> t = SymbolTable("aggregator", (Entry("Sum", sum, "add up"), Entry("Max", max, "largest")))
    >>> t.canonical("SUM"), t.get("max")([1, 3]), t.choices()
    ('Sum', 3, 'Sum or Max')
    >>> t.canonical("nope") is None
    True
    """

    what: str
    rows: Sequence[Entry[T]]

    def __post_init__(self) -> None:
        rows = tuple(self.rows)
        seen: dict[str, str] = {}
        for r in rows:
            if r.name.lower() in seen:
                raise ParamError(
                    f"expected one {self.what} named {r.name!r} (in any case), "
                    f"got {seen[r.name.lower()]!r} and {r.name!r}"
                )
            if not r.doc:
                raise ParamError(f"expected a one-line doc for {self.what} {r.name!r}, got none")
            seen[r.name.lower()] = r.name
        object.__setattr__(self, "rows", rows)

    @property
    def entries(self) -> Mapping[str, str]:
        """Name → one-line doc, in table order (what the docs list)."""
        return MappingProxyType({r.name: r.doc for r in self.rows})

    def canonical(self, name: str) -> str | None:
        """The entry's own spelling of ``name`` (any case), or None when absent."""
        for r in self.rows:
            if r.name.lower() == name.lower():
                return r.name
        return None

    def resolve(self, name: object, field: str) -> str:
        """The canonical spelling of ``name``, checked for the ``*Params`` field ``field``.

        Raises
        ------
        ParamError
            ``name`` is not in the table.
        """
        canon = self.canonical(str(name))
        if canon is None:
            raise ParamError(f"{field} must be one of {list(self)}, got {name!r}")
        return canon

    def get(self, name: str) -> T:
        """What ``name`` (any case) stands for.

        Raises
        ------
        ParamError
            ``name`` is not in the table.
        """
        canon = self.canonical(name)
        if canon is None:
            raise ParamError(f"expected a {self.what}, one of {', '.join(self)}; got {name!r}")
        return next(r.value for r in self.rows if r.name == canon)

    def choices(self) -> str:
        """The names as a phrase: ``"Count, CountNew or CountSum"``."""
        names = list(self)
        return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"

    def __iter__(self) -> Iterator[str]:
        return (r.name for r in self.rows)

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and self.canonical(name) is not None


#: Comparison operators, as written in the DSL, to their NumPy functions.
COMPARISONS: Mapping[str, Callable[[Any, Any], npt.NDArray[np.bool_]]] = MappingProxyType(
    {
        "<": np.less,
        "<=": np.less_equal,
        ">": np.greater,
        ">=": np.greater_equal,
        "==": np.equal,
    }
)

#: Element-wise matrix arithmetic.
ARITHMETIC: Mapping[str, Callable[[Any, Any], npt.NDArray[np.float64]]] = MappingProxyType(
    {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide}
)

#: What ``a op b`` is when the operands are swapped (``3 > x`` is ``x < 3``).
FLIPPED: Mapping[str, str] = MappingProxyType(
    {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "==": "=="}
)


# ---------------------------------------------------------------------- predicates


@dataclass(frozen=True)
class Comparison:
    """``column op value``, e.g. ``displacement < 3``."""

    column: str
    op: str
    value: float

    def __post_init__(self) -> None:
        if self.op not in COMPARISONS:
            raise ParamError(f"expected a comparison in {sorted(COMPARISONS)}, got {self.op!r}")


@dataclass(frozen=True)
class Logical:
    """``left and right`` or ``left or right``."""

    op: str
    left: Predicate
    right: Predicate

    def __post_init__(self) -> None:
        if self.op not in ("and", "or"):
            raise ParamError(f"expected 'and' or 'or', got {self.op!r}")


@dataclass(frozen=True)
class Negation:
    """``not operand``."""

    operand: Predicate


#: A predicate tree.
Predicate = Comparison | Logical | Negation


def predicate_columns(p: Predicate) -> list[str]:
    """The column names a predicate reads, in order."""
    if isinstance(p, Comparison):
        return [p.column]
    if isinstance(p, Logical):
        return [*predicate_columns(p.left), *predicate_columns(p.right)]
    return predicate_columns(p.operand)


def evaluate(p: Predicate, columns: Mapping[str, npt.NDArray[Any]]) -> npt.NDArray[np.bool_]:
    """The predicate's mask over parallel ``columns`` (vectorised).

    Examples
    --------
    >>> p = Logical("and", Comparison("a", ">", 1.0), Negation(Comparison("b", "==", 0.0)))
    >>> evaluate(p, {"a": np.array([0.0, 2.0, 3.0]), "b": np.array([1.0, 1.0, 0.0])}).tolist()
    [False, True, False]
    """
    if isinstance(p, Comparison):
        if p.column not in columns:
            raise ParamError(f"expected a column in {sorted(columns)}, got {p.column!r}")
        return np.asarray(COMPARISONS[p.op](columns[p.column], p.value), dtype=np.bool_)
    if isinstance(p, Logical):
        left, right = evaluate(p.left, columns), evaluate(p.right, columns)
        return left & right if p.op == "and" else left | right
    return ~evaluate(p.operand, columns)


def format_predicate(p: Predicate) -> str:
    """The DSL text of a predicate, fully parenthesised where it nests."""
    if isinstance(p, Comparison):
        v = int(p.value) if float(p.value).is_integer() else p.value
        return f"{p.column} {p.op} {v}"
    if isinstance(p, Logical):
        return f"({format_predicate(p.left)} {p.op} {format_predicate(p.right)})"
    return f"not {format_predicate(p.operand)}"
