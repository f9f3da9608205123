"""Aggregate (M → M): one value per cell from the cell's observations (a static matrix)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np
import numpy.typing as npt

from skyquery.engine.context import BatchContext
from skyquery.engine.frames import Matrix
from skyquery.engine.ops._common import frame_cells, group_starts
from skyquery.engine.registry import Operator, operator, param
from skyquery.engine.tables import AGGREGATE_FUNCS
from skyquery.errors import ParamError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Seconds in the unit of Priority (hours).
PRIORITY_UNIT_S = 3600.0


@dataclass(frozen=True)
class AggregateParams:
    """The aggregation function: one of :data:`~skyquery.engine.tables.AGGREGATE_FUNCS`."""

    func: Annotated[
        str,
        param("symbol", table=AGGREGATE_FUNCS, doc="Sum, Max, Min, Mean, Count, Last or Priority"),
    ]

    def __post_init__(self) -> None:
        canon = AGGREGATE_FUNCS.canonical(str(self.func))
        if canon is None:
            raise ParamError(f"func must be one of {list(AGGREGATE_FUNCS)}, got {self.func!r}")
        object.__setattr__(self, "func", canon)


def reduce_cells(m: Matrix, func: str) -> tuple[IntArray, FloatArray]:
    """Cell ids and the ``func`` of their values (``Sum`` ... ``Last``), vectorised."""
    if len(m) == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    cid = m.cell_id
    order = np.lexsort((np.nan_to_num(m.t, nan=-np.inf), cid))
    c, v = cid[order], m.value[order]
    starts = np.flatnonzero(group_starts(c))
    if func == "Sum":
        out = np.add.reduceat(v, starts)
    elif func == "Max":
        out = np.maximum.reduceat(v, starts)
    elif func == "Min":
        out = np.minimum.reduceat(v, starts)
    elif func == "Count":
        out = np.diff(np.append(starts, len(v))).astype(np.float64)
    elif func == "Mean":
        out = np.add.reduceat(v, starts) / np.diff(np.append(starts, len(v)))
    elif func == "Last":
        out = v[np.append(starts[1:], len(v)) - 1]
    else:
        raise ParamError(f"expected a reducing function, got {func!r}")
    return c[starts], out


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


@operator("Aggregate")
class Aggregate(Operator[AggregateParams]):
    """Aggregate each cell's observations into one value (a static matrix).

    Functions: ``Sum``, ``Max``, ``Min``, ``Mean``, ``Count`` (observations), ``Last``
    (latest value) and ``Priority``: the cell's rates added up over time, in hours, since a
    drone last observed the cell (any frame whose footprint covers it resets it to 0).

    Example: ``priorities = Aggregate(rates, Priority)``.
    """

    inputs = (Matrix,)
    output = Matrix
    params_type = AggregateParams
    static_output = True

    def run(self, ctx: BatchContext, m: Matrix) -> Matrix:
        """One row per cell of ``m`` with the aggregated value."""
        if self.params.func == "Priority":
            cid, value = priority(ctx, m)
        else:
            cid, value = reduce_cells(m, self.params.func)
        i, j = np.divmod(cid, m.grid.n_cols)
        return Matrix(m.grid, i, j, np.full(len(cid), np.nan), value, static=True)
