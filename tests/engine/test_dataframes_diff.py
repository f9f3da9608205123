"""Row identity across versions of a dataframe: which rows of one version another holds."""

from __future__ import annotations

import numpy as np

from skyquery.engine.dataframes.diff import _present


def test_present_matches_rows_exactly() -> None:
    """Row membership: equal rows (NaN equal to NaN) are found, changed ones are not."""
    old = np.array([[1.0, 2.0], [3.0, np.nan], [5.0, 6.0]])
    cur = np.array([[3.0, np.nan], [1.0, 2.5], [5.0, 6.0], [7.0, 8.0]])
    assert _present(old, cur).tolist() == [True, False, True, False]
    assert _present(cur, old).tolist() == [False, True, True]
