"""Tests for skyquery.geo.grid: cell ids, boundaries, polygons and coverage."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Geod
from shapely.geometry import Polygon, box

from skyquery.errors import GeoError
from skyquery.geo.crs import Region
from skyquery.geo.grid import Grid

G10 = Grid(origin_m=(0.0, 0.0), cell_m=10.0, shape=(8, 10))


def test_square_covers_exactly_cells_2_to_4_by_3_to_5() -> None:
    """A square x 30..60, y 20..50 holds the centres of rows 2..4 and columns 3..5 only."""
    ids = G10.cells_in_polygon(box(30.0, 20.0, 60.0, 50.0))
    expected = [i * 10 + j for i in range(2, 5) for j in range(3, 6)]
    assert ids.tolist() == expected
    i, j = G10.id_to_ij(ids)
    assert sorted(set(i.tolist())) == [2, 3, 4]
    assert sorted(set(j.tolist())) == [3, 4, 5]


def test_coverage_fraction_of_half_covered_column() -> None:
    """A square x 35..60, y 20..50 covers column 3 by half and columns 4, 5 fully."""
    ids, frac = G10.coverage_fraction(box(35.0, 20.0, 60.0, 50.0))
    assert ids.tolist() == [i * 10 + j for i in range(2, 5) for j in range(3, 6)]
    assert frac.tolist() == pytest.approx([0.5, 1.0, 1.0] * 3, abs=1e-12)


def test_triangle_counts_centres_on_its_edge() -> None:
    """Triangle (0,0),(40,0),(0,40): centres with i + j <= 3 are in (i + j = 3 lie on the edge)."""
    g = Grid((0.0, 0.0), 10.0, (4, 4))
    ids = g.cells_in_polygon(Polygon([(0, 0), (40, 0), (0, 40)]))
    assert ids.tolist() == [0, 1, 2, 3, 4, 5, 6, 8, 9, 12]


def test_polygon_outside_grid_covers_nothing() -> None:
    """A polygon wholly east of the grid covers no cell and no area."""
    poly = box(200.0, 0.0, 210.0, 10.0)
    assert G10.cells_in_polygon(poly).tolist() == []
    ids, frac = G10.coverage_fraction(poly)
    assert ids.size == 0 and frac.size == 0


def test_cell_polygon_corners_by_hand() -> None:
    """Cell 14 of a 4x6 grid of 5 m cells at (100, 200) is (2, 2): x 110..115, y 210..215."""
    g = Grid(origin_m=(100.0, 200.0), cell_m=5.0, shape=(4, 6))
    poly = g.cell_polygon(14)
    assert list(poly.exterior.coords) == [
        (115.0, 210.0),
        (115.0, 215.0),
        (110.0, 215.0),
        (110.0, 210.0),
        (115.0, 210.0),
    ]
    x, y = g.id_centre_m([14])
    assert (x.tolist(), y.tolist()) == ([112.5], [212.5])


@pytest.mark.parametrize(
    ("x", "y", "ij"),
    [
        (0.0, 0.0, (0, 0)),  # the south-west corner is in
        (10.0, 0.0, (0, 1)),  # an inner edge belongs to the cell to the east
        (0.0, 10.0, (1, 0)),  # ... and to the cell to the north
        (9.999, 9.999, (0, 0)),
        (40.0, 30.0, (2, 3)),  # the outer north-east corner is closed
        (40.0, 5.0, (0, 3)),  # the outer east edge is closed
        (20.0, 30.0, (2, 2)),  # the outer north edge is closed
        (40.0001, 5.0, (-1, -1)),
        (-1e-9, 5.0, (-1, -1)),
        (5.0, 30.0001, (-1, -1)),
        (math.nan, 5.0, (-1, -1)),
    ],
)
def test_cell_of_boundary_rule(x: float, y: float, ij: tuple[int, int]) -> None:
    """cell_of follows the half-open rule with a closed outer edge and flags outside with -1."""
    g = Grid((0.0, 0.0), 10.0, (3, 4))
    i, j = g.cell_of([x], [y])
    assert (int(i[0]), int(j[0])) == ij
    expected_id = -1 if ij[0] < 0 else ij[0] * 4 + ij[1]
    assert g.cell_id([x], [y]).tolist() == [expected_id]


def test_cell_of_keeps_input_shape() -> None:
    """cell_id of a (2, 2) array of points is a (2, 2) array."""
    ids = G10.cell_id([[5.0, 15.0], [95.0, 1000.0]], [[5.0, 5.0], [75.0, 5.0]])
    assert ids.tolist() == [[0, 1], [79, -1]]


def test_lonlat_to_local_to_cell_round_trip() -> None:
    """A point 25 m east and 35 m north of the anchor (by geodesic) lands in cell (8, 7)."""
    region = Region("frankfurt", anchor_lon=8.68, anchor_lat=50.11)
    az_deg = math.degrees(math.atan2(25.0, 35.0))  # clockwise from north
    lon, lat, _ = Geod(ellps="WGS84").fwd(8.68, 50.11, az_deg, math.hypot(25.0, 35.0))
    x, y = region.to_local([lon], [lat])
    assert (float(x[0]), float(y[0])) == pytest.approx((25.0, 35.0), abs=1e-6)
    g = Grid(origin_m=(-50.0, -50.0), cell_m=10.0, shape=(10, 10))
    i, j = g.cell_of(x, y)
    assert (int(i[0]), int(j[0])) == (8, 7)
    assert g.cell_id(x, y).tolist() == [87]
    cx, cy = g.centre_m(i, j)
    back_lon, back_lat = region.to_lonlat(cx, cy)
    assert g.cell_id(*region.to_local(back_lon, back_lat)).tolist() == [87]


@pytest.mark.parametrize(
    ("bounds", "cell", "shape"),
    [
        ((0.0, 0.0, 25.0, 10.0), 10.0, (1, 3)),
        ((0.0, 0.0, 30.0, 10.0), 10.0, (1, 3)),  # exact multiple: no extra cell
        ((0.0, 0.0, 0.3, 0.1), 0.1, (1, 3)),  # 0.3 / 0.1 = 2.9999999999999996
        ((0.0, 0.0, 31.0, 10.0), 10.0, (1, 4)),
        ((-5.0, -5.0, -4.0, -4.0), 10.0, (1, 1)),
    ],
)
def test_covering_shape(
    bounds: tuple[float, float, float, float], cell: float, shape: tuple[int, int]
) -> None:
    """Grid.covering picks the smallest shape whose closed bounds hold the given bounds."""
    g = Grid.covering(bounds, cell)
    assert g.shape == shape
    assert g.origin_m == (bounds[0], bounds[1])
    assert g.cell_id([bounds[2]], [bounds[3]]).tolist() == [g.n_cells - 1]


ORIGIN = (0, 0)
S = (2, 2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (
            {"origin_m": ORIGIN, "cell_m": 0.0, "shape": S},
            r"cell_m must be a finite number > 0, got 0\.0",
        ),
        ({"origin_m": ORIGIN, "cell_m": math.nan, "shape": S}, r"cell_m must be .* > 0, got nan"),
        ({"origin_m": ORIGIN, "cell_m": "ten", "shape": S}, r"cell_m must be a number, got 'ten'"),
        (
            {"origin_m": ORIGIN, "cell_m": 1.0, "shape": (0, 2)},
            r"shape must be two integers \(n_rows, n_cols\) >= 1, got \(0, 2\)",
        ),
        (
            {"origin_m": ORIGIN, "cell_m": 1.0, "shape": (2.5, 2)},
            r"shape must be two .* got \(2\.5, 2\)",
        ),
        (
            {"origin_m": ORIGIN, "cell_m": 1.0, "shape": (2, 2, 2)},
            r"shape must be two .* got \(2, 2, 2\)",
        ),
        (
            {"origin_m": ("a", 0), "cell_m": 1.0, "shape": S},
            r"origin_m must be two numbers \(x0, y0\), got \('a', 0\)",
        ),
        (
            {"origin_m": (math.inf, 0), "cell_m": 1.0, "shape": S},
            r"origin_m must be finite, got \(inf, 0\)",
        ),
    ],
)
def test_bad_grid_params(kwargs: dict[str, object], match: str) -> None:
    """Invalid grid parameters raise GeoError naming the parameter and the value."""
    with pytest.raises(GeoError, match=match):
        Grid(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (
            lambda: Grid.covering((0, 0, 0, 10), 1.0),
            r"xmax > xmin and ymax > ymin, got \(0, 0, 0, 10\)",
        ),
        (
            lambda: Grid.covering((0, 0, 10), 1.0),
            r"four numbers \(xmin, ymin, xmax, ymax\), got \(0, 0, 10\)",
        ),
        (
            lambda: Grid.covering((0, 0, 10, 10), -1.0),
            r"cell_m must be a finite number > 0, got -1\.0",
        ),
        (lambda: G10.ij_to_id([8], [0]), r"row index i must be in \[0, 7\], got 8"),
        (lambda: G10.ij_to_id([0], [-1]), r"column index j must be in \[0, 9\], got -1"),
        (lambda: G10.id_to_ij([80]), r"cell id must be in \[0, 79\], got 80"),
        (lambda: G10.id_to_ij([1.5]), r"cell id must be integers, got an array of dtype float64"),
        (
            lambda: G10.from_north_up(np.zeros((3, 3))),
            r"must have shape \(8, 10\) \(rows, cols\), got \(3, 3\)",
        ),
        (lambda: G10.cell_of([1.0, 2.0], [1.0]), r"one shape, got \(2,\) and \(1,\)"),
        (
            lambda: G10.cells_in_polygon([(0, 0)]),
            r"expected a shapely geometry in local metres, got list",
        ),
        (lambda: Grid.from_dict({"cell_m": 1.0}), r"missing \['origin_m', 'shape'\]"),
        (
            lambda: Grid.from_dict({"origin_m": [0, 0], "cell_m": 1.0, "shape": 4}),
            r"shape must be two .* got 4",
        ),
    ],
)
def test_bad_grid_calls(call: object, match: str) -> None:
    """Bad bounds, indices, arrays and dicts raise GeoError saying what was expected."""
    with pytest.raises(GeoError, match=match):
        call()  # type: ignore[operator]


def test_dict_round_trip_through_json() -> None:
    """to_dict gives the documented JSON form and from_dict restores an equal grid."""
    g = Grid(origin_m=(-12.5, 40.0), cell_m=2.5, shape=(3, 7))
    d = g.to_dict()
    assert d == {"origin_m": [-12.5, 40.0], "cell_m": 2.5, "shape": [3, 7]}
    assert Grid.from_dict(json.loads(json.dumps(d))) == g


def test_north_up_flip() -> None:
    """Row 0 of a north-up array is the grid's last (northern) row, and back."""
    g = Grid((0.0, 0.0), 1.0, (3, 2))
    img = np.array([[1, 2], [3, 4], [5, 6]])  # row 0 = north
    vals = g.from_north_up(img)
    assert vals.tolist() == [[5, 6], [3, 4], [1, 2]]
    assert g.to_north_up(vals).tolist() == img.tolist()


def test_centres_and_mask_of() -> None:
    """centres_m gives x[i, j] and y[i, j]; mask_of marks exactly the given ids."""
    g = Grid((100.0, -20.0), 2.0, (2, 3))
    x, y = g.centres_m()
    assert x.tolist() == [[101.0, 103.0, 105.0], [101.0, 103.0, 105.0]]
    assert y.tolist() == [[-19.0, -19.0, -19.0], [-17.0, -17.0, -17.0]]
    assert g.mask_of([1, 5]).tolist() == [[False, True, False], [False, False, True]]


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    x0=st.floats(-1e5, 1e5),
    y0=st.floats(-1e5, 1e5),
    cell=st.floats(0.05, 500.0),
    n_rows=st.integers(1, 300),
    n_cols=st.integers(1, 300),
    data=st.data(),
)
def test_id_ij_centre_round_trips(
    x0: float, y0: float, cell: float, n_rows: int, n_cols: int, data: st.DataObject
) -> None:
    """cell id -> (i, j) -> id and id -> centre -> cell id return the start."""
    g = Grid((x0, y0), cell, (n_rows, n_cols))
    ids = np.asarray(data.draw(st.lists(st.integers(0, g.n_cells - 1), min_size=1, max_size=20)))
    i, j = g.id_to_ij(ids)
    assert np.array_equal(g.ij_to_id(i, j), ids)
    x, y = g.id_centre_m(ids)
    assert np.array_equal(g.cell_id(x, y), ids)
    ci, cj = g.cell_of(*g.centre_m(i, j))
    assert np.array_equal(ci, i) and np.array_equal(cj, j)
