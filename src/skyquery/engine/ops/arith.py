"""Matrix arithmetic and comparisons, element-wise (``roads * (1 - crosswalks)``).

Programs write these as expressions, not calls; the planner turns each ``a op b`` into an
``Arithmetic`` node. Operands are matrices or numbers. Two static matrices combine cell by
cell; a static matrix broadcasts over a time-varying one (each row takes the static value of
its cell); two time-varying matrices combine rows with the same cell and time. A row exists
only where both operands have a value. Comparisons give 1 (true) or 0 (false).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from skyquery.engine.dataframes import Matrix
from skyquery.engine.registry import Operator, operator, param
from skyquery.engine.tables import ARITHMETIC, COMPARISONS
from skyquery.errors import ParamError

#: Every operator symbol Arithmetic accepts.
SYMBOLS: tuple[str, ...] = (*ARITHMETIC, *COMPARISONS)


@dataclass(frozen=True)
class ArithmeticParams:
    """``left op right``; a number operand is given here, a matrix operand is an input.

    Parameters
    ----------
    op : str
        One of ``+ - * / < <= > >= ==``.
    left, right : float or None
        The number on that side, or None when that side is a matrix input.
    """

    op: Annotated[str, param("string", doc="+ - * / < <= > >= ==")]
    left: Annotated[float | None, param("number", doc="number on the left (None: a matrix)")] = None
    right: Annotated[float | None, param("number", doc="number on the right (None: a matrix)")] = (
        None
    )

    def __post_init__(self) -> None:
        if self.op not in SYMBOLS:
            raise ParamError(f"op must be one of {list(SYMBOLS)}, got {self.op!r}")
        if self.left is not None and self.right is not None:
            raise ParamError("at least one operand of matrix arithmetic must be a matrix")
        for v in (self.left, self.right):
            if v is not None and not math.isfinite(v):
                raise ParamError(f"a number operand must be finite, got {v!r}")


def _apply(op: str, a: Any, b: Any) -> Any:
    with np.errstate(divide="ignore", invalid="ignore"):
        if op in COMPARISONS:
            return COMPARISONS[op](a, b).astype(np.float64)
        return ARITHMETIC[op](a, b).astype(np.float64)


def combine(op: str, a: Matrix, b: Matrix) -> Matrix:
    """``a op b`` for two matrices on one grid (see the module docstring)."""
    if a.grid != b.grid:
        raise ParamError(
            f"expected matrices on one grid, got cells of {a.grid.cell_m} m and {b.grid.cell_m} m"
        )
    if a.static and b.static:
        da = np.full(a.grid.n_cells, np.nan)
        db = np.full(a.grid.n_cells, np.nan)
        da[a.cell_id], db[b.cell_id] = a.value, b.value
        has = np.zeros(a.grid.n_cells, bool)
        has[a.cell_id] = True
        both = np.zeros(a.grid.n_cells, bool)
        both[b.cell_id] = True
        cid = np.flatnonzero(has & both)
        i, j = np.divmod(cid, a.grid.n_cols)
        return Matrix(a.grid, i, j, np.full(len(cid), np.nan), _apply(op, da[cid], db[cid]), True)
    if a.static != b.static:
        tv, st = (b, a) if a.static else (a, b)
        dense = np.full(st.grid.n_cells, np.nan)
        has = np.zeros(st.grid.n_cells, bool)
        dense[st.cell_id], has[st.cell_id] = st.value, True
        rows = tv[has[tv.cell_id]]
        sv = dense[rows.cell_id]
        v = _apply(op, sv, rows.value) if a.static else _apply(op, rows.value, sv)
        return Matrix(rows.grid, rows.i, rows.j, rows.t, v, False, dict(rows.extra))
    # Both time-varying: rows with equal (cell, t).
    ka = np.rec.fromarrays([a.cell_id, a.t])
    kb = np.rec.fromarrays([b.cell_id, b.t])
    _, ia, ib = np.intersect1d(ka, kb, return_indices=True)
    ra = a[ia]
    return Matrix(a.grid, ra.i, ra.j, ra.t, _apply(op, ra.value, b.value[ib]), False)


@operator("Arithmetic")
class Arithmetic(Operator[ArithmeticParams]):
    """Element-wise ``+ - * /`` and comparisons ``< <= > >= ==`` of matrices and numbers.

    Written as an expression, e.g. ``noncrosswalk = roads * (1 - crosswalks)`` or
    ``open = counts > capacities/2``; a static matrix broadcasts over a time-varying one, and
    comparisons give 1 or 0.
    """

    inputs = (Matrix, Matrix)
    output = Matrix
    params_type = ArithmeticParams

    def run(self, ctx: Any, *mats: Matrix) -> Matrix:
        """Apply the operator to the one or two matrix operands."""
        p = self.params
        if len(mats) == 2:
            return combine(p.op, mats[0], mats[1])
        (m,) = mats
        v = _apply(p.op, p.left, m.value) if p.left is not None else _apply(p.op, m.value, p.right)
        return Matrix(m.grid, m.i, m.j, m.t, v, m.static, dict(m.extra))
