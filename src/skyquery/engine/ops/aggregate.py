"""Aggregate (M → M): one value per cell from the cell's observations (a static matrix).

The functions are one table, :data:`AGGREGATE_FUNCS`: each row is a function
``(ctx, matrix) -> (cell ids, values)`` with its DSL name and a one-line doc. Adding a
function is one function here plus one row.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated

import numpy as np

from skyquery.arrays import FloatArray, IntArray
from skyquery.engine.context import BatchContext
from skyquery.engine.dataframes import Matrix
from skyquery.engine.ops._common import frame_cells, group_starts
from skyquery.engine.registry import Operator, operator, param
from skyquery.engine.tables import Entry, SymbolTable

#: Seconds in the unit of Priority (hours).
PRIORITY_UNIT_S = 3600.0


def _sorted_cells(m: Matrix) -> tuple[IntArray, FloatArray, IntArray]:
    """Each row's cell id and value, ordered by cell then time, and where each cell starts."""
    cid = m.cell_id
    order = np.lexsort((np.nan_to_num(m.t, nan=-np.inf), cid))
    c, v = cid[order], m.value[order]
    return c, v, np.flatnonzero(group_starts(c))


def _reducer(
    reduce: Callable[[FloatArray, IntArray], FloatArray],
) -> Callable[[BatchContext, Matrix], tuple[IntArray, FloatArray]]:
    """An aggregate function from ``reduce(values, starts)`` over each cell's time-ordered
    values (``starts``: where each cell's run begins)."""

    def fn(ctx: BatchContext, m: Matrix) -> tuple[IntArray, FloatArray]:
        if len(m) == 0:
            return np.zeros(0, np.int64), np.zeros(0)
        c, v, starts = _sorted_cells(m)
        return c[starts], reduce(v, starts)

    return fn


def _count(v: FloatArray, starts: IntArray) -> FloatArray:
    """The number of observations of each cell."""
    return np.diff(np.append(starts, len(v))).astype(np.float64)


def _mean(v: FloatArray, starts: IntArray) -> FloatArray:
    """The mean value of each cell."""
    return np.add.reduceat(v, starts) / _count(v, starts)


def _last(v: FloatArray, starts: IntArray) -> FloatArray:
    """The latest value of each cell."""
    return v[np.append(starts[1:], len(v)) - 1]


def last_observed(ctx: BatchContext, m: Matrix) -> FloatArray:
    """Per cell of ``m``'s grid, the latest frame time whose footprint covers it (-inf)."""
    foot = ctx.all_footprints()
    key = f"last_seen/{m.grid.cell_m}"
    if key not in ctx.cache:
        fr, cell = frame_cells(foot, m.grid)
        out = np.full(m.grid.n_cells, -np.inf)
        np.maximum.at(out, cell, foot.t[fr])
        ctx.cache[key] = out
    last: FloatArray = ctx.cache[key]
    return last


def priority(ctx: BatchContext, rates: Matrix) -> tuple[IntArray, FloatArray]:
    """Rates added up (in hours) from each cell's last observation to ``ctx.now_t``.

    A static rate holds at all times. A time-varying rate is a step function: each row's
    value holds from its time to the next row's (the first row's value also before it).
    A cell never observed accumulates from the earliest frame time.
    """
    if len(rates) == 0 or not np.isfinite(ctx.now_t):
        return np.zeros(0, np.int64), np.zeros(0)
    seen = last_observed(ctx, rates)
    now = ctx.now_t
    cid = rates.cell_id
    if rates.static:
        start = np.maximum(seen[cid], ctx.start_t)
        return cid, rates.value * np.maximum(now - start, 0.0) / PRIORITY_UNIT_S
    order = np.lexsort((rates.t, cid))
    c, t, v = cid[order], rates.t[order], rates.value[order]
    first = group_starts(c)
    nxt = np.append(t[1:], np.inf)
    nxt[np.append(first[1:], True)] = np.inf  # the last row of each cell holds until now
    lo = np.where(first, -np.inf, t)  # the first row also holds before its time
    start = np.maximum(seen[c], ctx.start_t)
    seg = np.maximum(np.minimum(nxt, now) - np.maximum(lo, start), 0.0)
    starts = np.flatnonzero(first)
    return c[starts], np.add.reduceat(v * seg, starts) / PRIORITY_UNIT_S


#: The aggregate functions: ``(ctx, matrix) -> (cell ids, values)``, one row each.
AGGREGATE_FUNCS: SymbolTable[Callable[[BatchContext, Matrix], tuple[IntArray, FloatArray]]] = (
    SymbolTable(
        "Aggregate function",
        (
            Entry("Sum", _reducer(np.add.reduceat), "the sum of the cell's values"),
            Entry("Max", _reducer(np.maximum.reduceat), "the largest value"),
            Entry("Min", _reducer(np.minimum.reduceat), "the smallest value"),
            Entry("Mean", _reducer(_mean), "the mean value"),
            Entry("Count", _reducer(_count), "the number of observations"),
            Entry("Last", _reducer(_last), "the latest value"),
            Entry("Priority", priority,
                  "rates added up over time since the cell was last observed (hours)"),
        ),
    )
)  # fmt: skip


@dataclass(frozen=True)
class AggregateParams:
    """The aggregation function: one of :data:`AGGREGATE_FUNCS`."""

    func: Annotated[str, param("symbol", table=AGGREGATE_FUNCS)]

    def __post_init__(self) -> None:
        object.__setattr__(self, "func", AGGREGATE_FUNCS.resolve(self.func, "func"))


@operator("Aggregate")
class Aggregate(Operator[AggregateParams]):
    """Aggregate each cell's observations into one value (a static matrix).

    The function is a row of the table of Aggregate functions (below). ``Priority`` adds
    the cell's rates up over time, in hours, since a drone last observed the cell (any
    frame whose footprint covers it resets it to 0).

    Example: ``priorities = Aggregate(rates, Priority)``.
    """

    inputs = (Matrix,)
    output = Matrix
    params_type = AggregateParams
    static_output = True

    def run(self, ctx: BatchContext, m: Matrix) -> Matrix:
        """One row per cell of ``m`` with the aggregated value."""
        cid, value = AGGREGATE_FUNCS.get(self.params.func)(ctx, m)
        i, j = np.divmod(cid, m.grid.n_cols)
        return Matrix(m.grid, i, j, np.full(len(cid), np.nan), value, static=True)
