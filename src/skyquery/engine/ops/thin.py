"""Thin (M → M): morphological thinning of a matrix's non-zero cells to one-cell lines."""

from __future__ import annotations

from typing import Any

import numpy as np
from skimage.morphology import thin

from skyquery.engine.dataframes import Matrix
from skyquery.engine.registry import NoParams, Operator, operator


@operator("Thin")
class Thin(Operator[NoParams]):
    """Thin the non-zero cells to a skeleton one cell wide, so each blob (spot) is one cell.

    The cells with a latest value > 0 form a binary image, thinned with
    :func:`skimage.morphology.thin`; a compact blob becomes one cell, a strip becomes its
    centre line. The result is static: 1 on the skeleton, 0 in every other cell of the input.

    Example: ``spots = Thin(spots_bin)``.
    """

    inputs = (Matrix,)
    output = Matrix
    static_output = True

    def run(self, ctx: Any, m: Matrix) -> Matrix:
        """The thinned matrix on ``m``'s cells."""
        dense = m.to_dense(fill=0.0)
        skel = thin(np.nan_to_num(dense, nan=0.0) > 0)
        cid = np.unique(m.cell_id)
        i, j = np.divmod(cid, m.grid.n_cols)
        value = skel[i, j].astype(np.float64)
        return Matrix(m.grid, i, j, np.full(len(cid), np.nan), value, static=True)
