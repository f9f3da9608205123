"""Route files: the round trip, and every malformed file refused with one clear line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _plans import ANCHOR, REGION, plan

from skyquery.fleet.geofence import Geofence, GeofenceError
from skyquery.fleet.routefile import (
    RouteFileError,
    parse_lonlat,
    plan_from_cells,
    read_route_file,
    write_route_file,
)


def _good() -> dict[str, Any]:
    return plan().to_dict()


def test_route_file_round_trip(tmp_path: Path) -> None:
    """Written and read back: the same drone, anchor, altitude and waypoints (to 1e-9 deg)."""
    p = plan(points_m=((10.0, 20.0), (-30.0, 5.0)), dwell_s=4.0)
    back = read_route_file(write_route_file(p, tmp_path / "r.json"))
    assert back.drone == p.drone and back.region == p.region and back.alt_m == p.alt_m
    assert [w.cell for w in back.waypoints] == [0, 1]
    np.testing.assert_allclose(back.waypoints_m(), p.waypoints_m(), atol=1e-3)
    assert back.waypoints[1].dwell_s == 4.0
    assert back.geofence.radius_m == p.geofence.radius_m


def test_plan_from_cells_puts_cells_at_their_lonlat() -> None:
    """Router cells (local metres) become lon/lat waypoints that map back to the cells."""
    fp = plan_from_cells("d", REGION, 40.0, 9.0, (0.0, 0.0), [(50.0, 25.0), (0.0, -80.0)],
                         [120, 7], [20.0, 0.0])  # fmt: skip
    np.testing.assert_allclose(fp.waypoints_m(), [[50.0, 25.0], [0.0, -80.0]], atol=1e-6)
    assert [w.cell for w in fp.waypoints] == [120, 7] and fp.alt_m == 40.0
    assert fp.depot_lonlat == pytest.approx(ANCHOR)


def _with(**change: Any) -> dict[str, Any]:
    d = _good()
    for k, v in change.items():
        if v is None:
            d.pop(k)
        else:
            d[k] = v
    return d


def _wp(**change: Any) -> dict[str, Any]:
    d = _good()
    d["waypoints"][0].update(change)
    return d


BAD: list[tuple[Any, str]] = [
    ([1, 2], "expected a JSON object, got list"),
    (_with(format="v0"), "expected format 'skyquery-route/1', got 'v0'"),
    (_with(alt_m=None), r"missing keys \['alt_m'\]"),
    (_with(alt=3), r"unknown keys \['alt'\]"),
    (_with(alt_m=900), r"expected alt_m in \[2, 500\], got 900"),
    (_with(alt_m="high"), "expected alt_m as a finite number, got 'high'"),
    (_with(drone=""), "expected 'drone' as a non-empty name"),
    (_with(region={"lon": 1}), "region must have numeric 'lon' and 'lat'"),
    (_with(waypoints=[]), "expected a non-empty 'waypoints' list"),
    (_wp(lat=95.0), r"waypoint 0: expected lat in \[-90, 90\], got 95"),
    (_wp(x_m=500.0), r"waypoint 0: x_m/y_m \(500.0, -?0.0\) are 460.0 m from its lon/lat"),
    (_wp(cell=1.5), "waypoint 0: expected an integer 'cell', got 1.5"),
    (_wp(speed=3), r"waypoint 0: unknown keys \['speed'\]"),
    (_with(geofence={"radius_m": -1}), "geofence: expected radius_m > 0, got -1"),
]


@pytest.mark.parametrize(("doc", "match"), BAD)
def test_malformed_route_files_are_refused(tmp_path: Path, doc: Any, match: str) -> None:
    """Each fault gives one line naming the file and what was expected."""
    f = tmp_path / "r.json"
    f.write_text(json.dumps(doc))
    with pytest.raises(RouteFileError, match=match) as e:
        read_route_file(f)
    assert str(f) in str(e.value) and "\n" not in str(e.value)


def test_not_json_names_line_and_column(tmp_path: Path) -> None:
    """A syntax error points at its line and column."""
    f = tmp_path / "r.json"
    f.write_text('{\n  "format": ,\n}')
    with pytest.raises(RouteFileError, match=r"r.json:2:13: route file is not JSON"):
        read_route_file(f)


def test_missing_route_file_and_folder(tmp_path: Path) -> None:
    """A missing file and a folder are refused by name."""
    with pytest.raises(RouteFileError, match="does not exist"):
        read_route_file(tmp_path / "nope.json")
    with pytest.raises(RouteFileError, match="got the folder"):
        read_route_file(tmp_path)


def test_geofence_radius_ceiling_and_polygon() -> None:
    """A point 600 m out, a 150 m altitude and a point outside the polygon each violate."""
    x, y = REGION.to_lonlat([0.0, 600.0, 50.0], [0.0, 0.0, 50.0])
    pts = [(float(a), float(b)) for a, b in zip(x, y, strict=True)]
    sq = REGION.to_lonlat([-30.0, 30.0, 30.0, -30.0], [-30.0, -30.0, 30.0, 30.0])
    poly = tuple((float(a), float(b)) for a, b in zip(*sq, strict=True))
    f = Geofence(REGION, ANCHOR, 500.0, 120.0, poly)
    bad = f.violations(pts, 150.0)
    assert bad[0] == "altitude 150 m is above the fence ceiling 120 m"
    assert "waypoint 1" in bad[1] and "600 m from the depot" in bad[1]
    assert "waypoint 2" in bad[2] and "outside the fence polygon" in bad[2]
    assert f.violations(pts[:1], 60.0) == []
    with pytest.raises(GeofenceError, match=r"mission rejected before upload: .*\(and 2 more\)"):
        f.check(pts, 150.0)


@pytest.mark.parametrize(
    ("text", "match"),
    [("1,2,3", "as LON,LAT"), ("a,b", "as LON,LAT"), ("200,10", "lon in"), ("10,90", "lat in")],
)
def test_parse_lonlat_refuses(text: str, match: str) -> None:
    """LON,LAT options: two numbers in range."""
    with pytest.raises(RouteFileError, match=match):
        parse_lonlat(text, "--pad")
    assert parse_lonlat("-83.5,41.6", "--pad") == (-83.5, 41.6)
