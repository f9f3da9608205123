"""bench/_detect_worlds.py: the orthophoto world's stalls and its baked-car mask."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import _detect_worlds as dw


def test_stalls_are_two_rows_of_non_overlapping_2p7_by_5_m_rectangles() -> None:
    rings = dw.aukerman_stalls()
    polys = [Polygon(r) for r in rings]
    # Each row's edge is hypot(11, 103) px * 0.45 m = 46.6 m long: 17 stalls of 2.7 m.
    assert len(polys) == 34
    np.testing.assert_allclose([p.area for p in polys], 2.7 * 5.0, rtol=1e-3)
    union = shapely.union_all(polys)
    assert union.area == pytest.approx(34 * 13.5, rel=1e-3)
    # The two rows face each other across the aisle: the west row's stalls lie west of
    # the east row's, with a gap between (photo pixels 209-251 wide minus two stall depths).
    west, east = polys[:17], polys[17:]
    assert max(p.bounds[2] for p in west) < min(p.bounds[0] for p in east)


def test_baked_mask_covers_each_baked_car_and_nothing_5_m_away() -> None:
    b = dw.baked_cars_xy()
    assert b.shape == (10, 2)
    assert dw.baked_mask(b).all()
    # 0.45 m/px: the first baked car at photo pixel (205, 392.5) is at local
    # (-236.925 + 205 * 0.45, 182.25 - 392.5 * 0.45) = (-144.675, 5.625).
    np.testing.assert_allclose(b[0], [-144.675, 5.625])
    near = b[0] + [dw.BAKED_RADIUS_M - 0.1, 0.0]
    far = np.array([[-100.0, -20.0], [0.0, 0.0]])
    assert dw.baked_mask(near[None]).tolist() == [True]
    assert dw.baked_mask(far).tolist() == [False, False]
    assert dw.baked_mask(np.zeros((0, 2))).shape == (0,)


def test_aukerman_world_parks_cars_in_the_stalls(tmp_path: Path) -> None:
    if not (dw.SHARED_DATA / "imagery" / "aukerman_orthomosaic.png").is_file():
        pytest.skip("needs ../shared/data/imagery/aukerman_orthomosaic.png")
    world = dw.aukerman_world(tmp_path)
    assert world is not None
    plan = world.plan
    assert len(plan.spots) == 34
    assert len(plan.lots) == 1
    # Every stall belongs to the lot (so its cars follow the lot's day profile).
    assert set(plan.spot_lot) == {0}
    # Nine baked cars stand in the lot's footprint, the tenth on the road to its west.
    inside = [plan.lots[0].buffer(1.0).contains(shapely.Point(p)) for p in dw.baked_cars_xy()]
    assert sum(inside) == 9 and not inside[-1]


def test_toledo_stalls_and_zones() -> None:
    rings = dw.toledo_stalls()
    # Lot rows of 35 px and 43 px at 0.5 m/px (17.5 m, 21.5 m): 6 and 7 stalls of 2.7 m;
    # the kerb row of 170 px (85 m): 14 stalls of 6 m.
    assert len(rings) == 6 + 7 + 14
    areas = sorted(Polygon(r).area for r in rings)
    np.testing.assert_allclose(areas[:13], 13.5, rtol=1e-3)
    np.testing.assert_allclose(areas[13:], 6.0 * 2.4, rtol=1e-3)
    z = dw.toledo_zones_m()
    assert z.shape == (17, 3)
    # No stall sits on a baked car: each stall centre is outside every ignore zone.
    centres = np.array([Polygon(r).centroid.coords[0] for r in rings])
    d = np.hypot(centres[:, None, 0] - z[None, :, 0], centres[:, None, 1] - z[None, :, 1])
    assert (d > z[None, :, 2]).all()
    # The zones sit where the mosaic's pixels say: (323, 377) px at 0.5 m/px on a
    # 751 x 852 mosaic is (-187.75 + 161.5, 213 - 188.5) m.
    np.testing.assert_allclose(z[0], [-26.25, 24.5, 4.0])
