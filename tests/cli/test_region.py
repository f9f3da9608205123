"""``skyquery region set-reference / show`` and ``skyquery align --reference / --gcp``."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from skyquery.align.ortho import orthoimage
from skyquery.align.reference_io import write_reference_geotiff
from skyquery.sim import Route, ScenarioParams, World, WorldParams, run_flight
from skyquery.sim.gcp import GcpSimParams, write_flight_gcps


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 4 s, 5 fps simulated flight at a 1/4 camera (480 x 270), with a gcp_list.txt."""
    out = tmp_path_factory.mktemp("region") / "f1"
    run_flight(
        World(WorldParams(seed=1)),
        Route(np.array([[-30.0, 0.0], [30.0, 0.0]])),
        ScenarioParams(seed=2, minutes=4.0 / 60.0, fps=5.0, camera_scale=0.25, flight_id="f1"),
        out,
    )
    write_flight_gcps(out, GcpSimParams(n_gcps=5, noise_px=0.25, seed=1))
    return out


@pytest.fixture(scope="module")
def ortho(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """World seed 1's orthoimage around the route at 0.2 m/px, as a UTM 17N GeoTIFF."""
    w = World(WorldParams(seed=1))
    img, H = orthoimage(w, (-90.0, -50.0, 90.0, 50.0), 0.2)
    path = tmp_path_factory.mktemp("ortho") / "ortho.tif"
    return write_reference_geotiff(path, img, H, w.region, "EPSG:32617", 0.2)


def _median_m(out: str) -> float:
    m = re.search(r"error vs true poses: median ([0-9.]+) m", out)
    assert m is not None, out
    return float(m.group(1))


def test_the_region_reference_is_set_shown_and_used_by_align(
    cli, flight: Path, ortho: Path, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    """set-reference caches the features; align then anchors to them: cm, not GPS metres."""
    db = tmp_path / "p.duckdb"
    code, out, err = cli("align", flight, "--scale", "1", "--store", db, "--out", tmp_path / "a0")
    assert code == 0, err
    gps_m = _median_m(out)
    code, out, err = cli("region", "set-reference", "simcity", ortho, "--store", db)
    assert code == 0, err
    assert re.search(r"region simcity: reference .*ortho\.tif .* \d+ features at 0\.2 m/px", out)
    code, out, err = cli("region", "show", "simcity", "--store", db)
    assert code == 0, err
    assert f"reference: {ortho.resolve()}" in out and "flights: 1" in out
    code, out, err = cli("align", flight, "--scale", "1", "--store", db, "--out", tmp_path / "a1")
    assert code == 0, err
    assert "cached in the store" in out
    matched = re.search(r"reference: (\d+) of (\d+) key frames matched", out)
    assert matched is not None and int(matched.group(1)) >= 0.8 * int(matched.group(2)) > 0
    assert gps_m > 0.5 and _median_m(out) < 0.3 * gps_m


def test_region_commands_fail_in_one_line(cli, flight: Path, ortho: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """An unknown region, a file that is not a GeoTIFF, a missing store: exit 2, one line."""
    db = tmp_path / "p.duckdb"
    code, _, err = cli(
        "align", flight, "--method", "direct", "--store", db, "--out", tmp_path / "a"
    )
    assert code == 0, err
    code, _, err = cli("region", "set-reference", "nowhere", ortho, "--store", db)
    assert code == 2 and "expected a region 'nowhere'" in err and len(err.strip().splitlines()) == 1
    bad = tmp_path / "not.tif"
    bad.write_text("hello")
    code, _, err = cli("region", "set-reference", "simcity", bad, "--store", db)
    assert code == 2 and "expected a readable GeoTIFF at" in err
    code, _, err = cli("region", "show", "simcity", "--store", tmp_path / "none.duckdb")
    assert code == 2 and "expected a store file" in err


def test_align_with_a_reference_refuses_other_methods(cli, flight: Path, ortho: Path) -> None:  # type: ignore[no-untyped-def]
    """--reference anchors the fast methods only."""
    code, _, err = cli("align", flight, "--method", "direct", "--reference", ortho)
    assert code == 2
    assert "a reference or GCPs anchor the fast methods only, got --method direct" in err


def test_align_with_gcps_reports_their_residuals(cli, flight: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """--gcp gcp_list.txt: each control point's residual is printed, the error shrinks."""
    code, out, err = cli("align", flight, "--scale", "1", "--out", tmp_path / "a0")
    assert code == 0, err
    gps_m = _median_m(out)
    code, out, err = cli(
        "align", flight, "--scale", "1", "--gcp", flight / "gcp_list.txt", "--out", tmp_path / "a"
    )
    assert code == 0, err
    rows = re.findall(r"^\s+(gcp\d)\s+control\s+(\d+)\s+([0-9.]+)\s+([0-9.]+)", out, re.M)
    assert len(rows) >= 2 and all(float(mean) < 0.5 for _, _, mean, _ in rows)
    assert "FLAGGED" not in out
    assert _median_m(out) < gps_m
