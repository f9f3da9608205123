"""Families of small variants, as tables: aggregators, comparisons, arithmetic, models.

An operator parameter that names one of these (``ToMatrix(x, Count)``, ``Aggregate(m, SUM)``,
``ForecastRates(m, SimpleGaussian)``) is looked up case-insensitively in a
:class:`SymbolTable`. The docs and the planner's suggestions read the same tables.
Predicates (``displacement < 3 and duration > 5``) become :class:`Comparison` /
:class:`Logical` / :class:`Negation` trees and are evaluated column-wise with
:data:`COMPARISONS`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt

from skyquery.errors import ParamError


@dataclass(frozen=True)
class SymbolTable:
    """Named entries (name → one-line doc), looked up without regard to case.

    Examples
    --------
    >>> t = SymbolTable("aggregator", {"Sum": "add up", "Max": "largest"})
    >>> t.canonical("SUM")
    'Sum'
    >>> t.canonical("nope") is None
    True
    """

    what: str
    entries: Mapping[str, str]

    def __post_init__(self) -> None:
        lowered = [k.lower() for k in self.entries]
        if len(set(lowered)) != len(lowered):
            raise ParamError(f"{self.what} names must differ in more than case, got {lowered}")
        object.__setattr__(self, "entries", MappingProxyType(dict(self.entries)))

    def canonical(self, name: str) -> str | None:
        """The entry's own spelling of ``name`` (any case), or None when absent."""
        for k in self.entries:
            if k.lower() == name.lower():
                return k
        return None

    def __iter__(self) -> Iterator[str]:
        return iter(self.entries)

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and self.canonical(name) is not None


#: ToMatrix aggregators over the sequences that intersect a cell during an observation.
TOMATRIX_AGGREGATORS = SymbolTable(
    "ToMatrix aggregator",
    {
        "Count": "the number of sequences in the cell during the observation",
        "CountNew": "the number of those sequences not seen in that cell before",
        "CountSum": "the cumulative number of distinct sequences seen in the cell so far",
    },
)

#: Aggregate functions over each cell's observations.
AGGREGATE_FUNCS = SymbolTable(
    "Aggregate function",
    {
        "Sum": "the sum of the cell's values",
        "Max": "the largest value",
        "Min": "the smallest value",
        "Mean": "the mean value",
        "Count": "the number of observations",
        "Last": "the latest value",
        "Priority": "rates added up over time since the cell was last observed (hours)",
    },
)

#: Forecasting models of ForecastRates.
FORECAST_MODELS = SymbolTable(
    "forecasting model",
    {
        "SimpleGaussian": "a per-cell, per-time-of-day Gaussian of the differences",
        "GP": "a Gaussian process on the differences (scikit-learn)",
        "ARIMA": "an ARIMA model of the differences (statsforecast)",
        "MeanRevert": "a per-cell time-of-day profile; deviations from it decay",
        "TwoState": "MeanRevert for 0/1 matrices: P(1) relaxes to the cell's profile",
    },
)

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
