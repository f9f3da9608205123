"""ToMatrix (S → M): observations of grid cells, valued by an aggregator over sequences.

An *observation* of a cell is a maximal run of consecutive frames of one flight whose
footprints cover the cell (its centre lies in the footprint). Its time is the run's middle
(the mean of its first and last frame times). Its value is the aggregator over the sequences
that have a detection (box centre) in the cell during the run; an observed cell without any
gives 0. Cells that no frame covered have no row.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from skyquery.arrays import FloatArray, IntArray
from skyquery.engine.context import BatchContext
from skyquery.engine.dataframes import Footprints, Matrix, Sequences
from skyquery.engine.ops._common import flight_codes, frame_cells, grid_for, group_starts
from skyquery.engine.registry import Operator, operator, param
from skyquery.engine.tables import Entry, SymbolTable
from skyquery.errors import ParamError
from skyquery.geo.grid import Grid


@dataclass(frozen=True)
class Runs:
    """Observation runs: one row per (flight, cell, maximal run of covering frames)."""

    cell: IntArray
    first: IntArray  # first frame row (into the footprints table)
    last: IntArray
    t: FloatArray

    def __len__(self) -> int:
        return len(self.cell)


def observation_runs(foot: Footprints, grid: Grid) -> Runs:
    """The observation runs of every cell (``foot`` ordered by flight, then frame)."""
    fr, cell = frame_cells(foot, grid)
    if len(fr) == 0:
        e = np.zeros(0, np.int64)
        return Runs(e, e.copy(), e.copy(), np.zeros(0))
    _, fcode = np.unique(foot.flight_id.astype(str), return_inverse=True)
    order = np.lexsort((fr, cell))
    fr, cell = fr[order], cell[order]
    new = group_starts(cell)
    new[1:] |= (fr[1:] - fr[:-1] != 1) | (fcode[fr[1:]] != fcode[fr[:-1]])
    start = np.flatnonzero(new)
    end = np.append(start[1:], len(fr)) - 1
    first, last = fr[start], fr[end]
    return Runs(cell[start], first, last, 0.5 * (foot.t[first] + foot.t[last]))


def flight_runs(foot: Footprints, grid: Grid, memo: dict[Any, Any] | None = None) -> Runs:
    """:func:`observation_runs` flight by flight, each flight's runs kept in ``memo``.

    A run never spans flights, so the runs of a flight depend on its frames alone and are
    computed once however many batches follow (``foot``'s flights must be contiguous).
    """
    if memo is None or len(foot) == 0:
        return observation_runs(foot, grid)
    starts = np.flatnonzero(group_starts(foot.flight_id))
    ends = np.append(starts[1:], len(foot))
    parts = []
    for a, b in zip(starts.tolist(), ends.tolist(), strict=True):  # one step per flight
        key = ("runs", grid.origin_m, grid.cell_m, grid.shape, str(foot.flight_id[a]), b - a)
        if key not in memo:
            memo[key] = observation_runs(foot[a:b], grid)
        r: Runs = memo[key]
        parts.append(Runs(r.cell, r.first + a, r.last + a, r.t))
    return Runs(
        np.concatenate([r.cell for r in parts]),
        np.concatenate([r.first for r in parts]),
        np.concatenate([r.last for r in parts]),
        np.concatenate([r.t for r in parts]),
    )


def run_members(
    seqs: Sequences, foot: Footprints, runs: Runs, grid: Grid
) -> tuple[IntArray, IntArray]:
    """Unique ``(run, sequence row)`` pairs: the sequences seen in each observation."""
    d = seqs.detections
    mem = seqs.members
    seq_row = seqs.sequence_of_member
    # Frame row of each member detection: match (flight, frame_idx) against the footprints.
    # Flights as small codes, looked up once per run of equal names (no string sort).
    fcode, names = flight_codes(foot.flight_id)
    index = {f: k for k, f in enumerate(names)}
    big = np.int64(max(int(foot.frame_idx.max()) + 1, 1)) if len(foot) else np.int64(1)
    fkey = fcode * big + foot.frame_idx
    korder = np.argsort(fkey, kind="stable")
    dflight = d.flight_id[mem]
    dstarts = np.flatnonzero(group_starts(dflight)) if len(dflight) else np.zeros(0, np.int64)
    run_code = np.fromiter(
        (index.get(f, -1) for f in dflight[dstarts].tolist()), np.int64, len(dstarts)
    )
    dcode = np.repeat(run_code, np.diff(np.append(dstarts, len(dflight))))
    dcode_ok = dcode >= 0
    dkey = np.maximum(dcode, 0) * big + d.frame_idx[mem]
    pos = np.searchsorted(fkey[korder], dkey)
    pos_c = np.minimum(pos, len(korder) - 1)
    found = dcode_ok & (pos < len(korder)) & (fkey[korder][pos_c] == dkey)
    frow = korder[pos_c]
    # The run of each member: the run of its cell that starts at or before its frame.
    # Centres of the members only (not of the whole pool); the same arithmetic as x_m.
    dcell = grid.cell_id(
        0.5 * (d.xmin_m[mem] + d.xmax_m[mem]), 0.5 * (d.ymin_m[mem] + d.ymax_m[mem])
    )
    ok = found & (dcell >= 0)
    n_rows = np.int64(len(foot) + 1)
    rkey = runs.cell * n_rows + runs.first
    rorder = np.argsort(rkey, kind="stable")
    qkey = dcell * n_rows + frow
    k = np.searchsorted(rkey[rorder], qkey, side="right") - 1
    kc = np.maximum(k, 0)
    run = rorder[kc]
    ok &= (k >= 0) & (runs.cell[run] == dcell) & (runs.last[run] >= frow)
    pairs = run[ok].astype(np.int64) * np.int64(len(seqs) + 1) + seq_row[ok]
    # A sequence's members come in time order, so most of a run's repeats are neighbours:
    # dropping those first leaves np.unique far fewer values to sort (the same set).
    if len(pairs) > 1:
        pairs = pairs[np.append(True, pairs[1:] != pairs[:-1])]
    pairs = np.unique(pairs)
    return pairs // np.int64(len(seqs) + 1), pairs % np.int64(len(seqs) + 1)


def _count(runs: Runs, run: IntArray, seq: IntArray) -> FloatArray:
    """The number of sequences in each run."""
    return np.bincount(run, minlength=len(runs)).astype(np.float64)


def _count_new(runs: Runs, run: IntArray, seq: IntArray) -> FloatArray:
    """The number of each run's sequences whose first observation in the cell it is."""
    # First observation (by time, then run row) of each (cell, sequence) pair.
    cell = runs.cell[run]
    order = np.lexsort((run, runs.t[run], cell, seq))
    firsts = group_starts(cell[order] + (seq[order] << np.int64(32)))
    return np.bincount(run[order][firsts], minlength=len(runs)).astype(np.float64)


def _count_sum(runs: Runs, run: IntArray, seq: IntArray) -> FloatArray:
    """CountNew added up over each cell's runs in time order."""
    n = len(runs)
    new = _count_new(runs, run, seq)
    order = np.lexsort((np.arange(n), runs.t, runs.cell))
    c = np.cumsum(new[order])
    starts = group_starts(runs.cell[order])
    base = np.maximum.accumulate(np.where(starts, np.arange(n), 0))
    before = np.where(base > 0, c[np.maximum(base - 1, 0)], 0.0)
    out = np.empty(n)
    out[order] = c - before
    return out


@dataclass(frozen=True)
class RunAggregator:
    """What a ToMatrix aggregator computes, and whether it adds up over sequences.

    Attributes
    ----------
    fn
        ``fn(runs, run, seq)``: the value of every run from its ``(run, sequence)`` pairs.
    additive
        The value is a sum over sequences of what each adds (``Count``, ``CountNew``), so
        that a change of the input updates the previous matrix (:meth:`ToMatrix.update_delta`).
    """

    fn: Callable[[Runs, IntArray, IntArray], FloatArray]
    additive: bool


#: The ToMatrix aggregators over the sequences that intersect a cell during an observation.
TOMATRIX_AGGREGATORS: SymbolTable[RunAggregator] = SymbolTable(
    "ToMatrix aggregator",
    (
        Entry("Count", RunAggregator(_count, additive=True),
              "the number of sequences in the cell during the observation"),
        Entry("CountNew", RunAggregator(_count_new, additive=True),
              "the number of those sequences not seen in that cell before"),
        Entry("CountSum", RunAggregator(_count_sum, additive=False),
              "the cumulative number of distinct sequences seen in the cell so far"),
    ),
)  # fmt: skip


def aggregate_runs(func: str, runs: Runs, run: IntArray, seq: IntArray) -> FloatArray:
    """The value of every run under the aggregator ``func`` from its ``(run, sequence)`` pairs."""
    return TOMATRIX_AGGREGATORS.get(func).fn(runs, run, seq)


@dataclass(frozen=True)
class ToMatrixParams:
    """The aggregator and the cell size.

    Parameters
    ----------
    func : str
        One of :data:`TOMATRIX_AGGREGATORS` (any case).
    cell : float or None
        Cell side in metres; None takes the project default (the planner fills it in).
    """

    func: Annotated[str, param("symbol", table=TOMATRIX_AGGREGATORS)]
    cell: Annotated[float | None, param("number", doc="cell side in metres (project default)")] = (
        None
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "func", TOMATRIX_AGGREGATORS.resolve(self.func, "func"))
        if self.cell is not None and not (float(self.cell) > 0 and np.isfinite(self.cell)):
            raise ParamError(f"cell must be a finite number of metres > 0, got {self.cell!r}")


@operator("ToMatrix")
class ToMatrix(Operator[ToMatrixParams]):
    """Turn sequences into a matrix of cell observations, valued by an aggregator.

    An observation is a maximal run of consecutive frames of one flight whose footprints
    cover the cell; its time is the run's middle and its value the aggregator (``Count``,
    ``CountNew``, ``CountSum``) over the sequences with a detection in the cell during the
    run. An observed cell with none gives 0; an unobserved cell has no row.

    Example: ``raw = ToMatrix(parked, Count, 64)``.
    """

    inputs = (Sequences,)
    output = Matrix
    params_type = ToMatrixParams

    def _runs(self, ctx: BatchContext) -> tuple[Grid, Footprints, Runs]:
        if self.params.cell is None:
            raise ParamError("ToMatrix needs a cell size; the planner fills in the default")
        grid = grid_for(ctx, self.params.cell)
        foot = ctx.all_footprints()
        key = f"runs/{grid.cell_m}"
        if key not in ctx.cache:
            ctx.cache[key] = flight_runs(foot, grid, getattr(ctx, "memo", None))
        runs: Runs = ctx.cache[key]
        return grid, foot, runs

    def update_delta(
        self, ctx: BatchContext, previous: Matrix, seqs: Sequences, removed: Sequences | None,
        added: Sequences,
    ) -> Matrix | None:  # fmt: skip
        """The matrix after the input changed, from the previous matrix.

        ``Count`` and ``CountNew`` are sums over sequences of what each sequence adds to
        each observation, so the new values are the previous ones (observations of the
        earlier flights; the new flights' start at 0), less what the ``removed`` (left or
        changed) sequences added, plus what the ``added`` ones add: the same numbers as
        :meth:`run`. Returns None (recompute) for an aggregator that is not additive
        (``CountSum``) or when ``previous`` does not hold exactly the earlier flights'
        observations.
        """
        func = self.params.func
        if not TOMATRIX_AGGREGATORS.get(func).additive:
            return None
        grid, foot, runs = self._runs(ctx)
        i, j = np.divmod(runs.cell, grid.n_cols)
        fl = foot.flight_id[runs.first]
        is_new = np.isin(fl, np.asarray(list(ctx.new_flights), dtype=object))
        order = np.lexsort((runs.t, j, i))
        old = order[~is_new[order]]
        if len(previous) != len(old) or not (
            np.array_equal(previous.i, i[old]) and np.array_equal(previous.j, j[old])
            and np.array_equal(previous.t, runs.t[old], equal_nan=True)
        ):  # fmt: skip
            return None
        value = np.zeros(len(runs))
        value[old] = previous.value
        for part, sign in ((added, 1.0), (removed, -1.0)):
            if part is not None and len(part):
                run, seq = run_members(part, foot, runs, grid)
                value += sign * aggregate_runs(func, runs, run, seq)
        return Matrix(grid, i, j, runs.t, value, extra={"flight_id": fl}).sorted()

    def run(self, ctx: BatchContext, seqs: Sequences) -> Matrix:
        """Observations of every cell over every flight so far."""
        grid, foot, runs = self._runs(ctx)
        run, seq = run_members(seqs, foot, runs, grid) if len(seqs) else (
            np.zeros(0, np.int64), np.zeros(0, np.int64))  # fmt: skip
        value = aggregate_runs(self.params.func, runs, run, seq)
        i, j = np.divmod(runs.cell, grid.n_cols)
        m = Matrix(grid, i, j, runs.t, value, extra={"flight_id": foot.flight_id[runs.first]})
        return m.sorted()
