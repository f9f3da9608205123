"""Global groups in the store: a region's groups round-trip with their vote counts."""

from __future__ import annotations

import numpy as np

from skyquery.align import GlobalGroups
from skyquery.align.stable import ClosedGroups
from skyquery.store.catalog import Catalog
from skyquery.store.groups import load_groups, save_groups


def _closed(x_m: float, gid: int) -> ClosedGroups:
    desc = np.zeros((1, 128), dtype=np.float32)
    desc[0, 7] = 300.0
    return ClosedGroups(
        np.array([[x_m, 2.0, 0.5]]), desc, np.array([4]), np.array([gid], dtype=np.int64)
    )


def test_saved_groups_load_back_with_counts_and_keep_averaging(cat: Catalog) -> None:
    """Votes at 1 and 3 m, stored and reloaded, then a 5 m vote: mean (1 + 3 + 5)/3 = 3 m."""
    g = GlobalGroups()
    g.merge(_closed(1.0, -1), 1.5, 250.0)
    g.merge(_closed(3.0, 0), 1.5, 250.0)
    assert save_groups(cat, "r1", g.to_columns()) == 1
    cols = load_groups(cat, "r1")
    assert cols is not None
    assert cols["count"].tolist() == [2]
    assert cols["x_m"].tolist() == [2.0]
    assert float(cols["desc"][0, 7]) == 300.0
    h = GlobalGroups.from_columns(cols)
    h.merge(_closed(5.0, 0), 1.5, 250.0)
    assert int(h.count[0]) == 3
    assert float(h.xyz_m[0, 0]) == 3.0


def test_saving_replaces_only_that_regions_groups(cat: Catalog) -> None:
    """A second save of region r1 replaces its rows; region r2 and unknown r3 are untouched."""
    g = GlobalGroups()
    g.merge(_closed(1.0, -1), 1.5, 250.0)
    save_groups(cat, "r1", g.to_columns())
    save_groups(cat, "r2", g.to_columns())
    g.merge(_closed(40.0, -1), 1.5, 250.0)
    save_groups(cat, "r1", g.to_columns())
    r1, r2 = load_groups(cat, "r1"), load_groups(cat, "r2")
    assert r1 is not None and r2 is not None
    assert r1["x_m"].tolist() == [1.0, 40.0]
    assert r2["x_m"].tolist() == [1.0]
    assert load_groups(cat, "r3") is None
