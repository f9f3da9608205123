"""``skyquery align`` on a tiny simulated flight directory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skyquery.sim import Route, ScenarioParams, World, WorldParams, run_flight


@pytest.fixture(scope="module")
def tiny_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2 s, 5 fps simulated flight at a 1/6 camera."""
    out = tmp_path_factory.mktemp("align") / "f1"
    run_flight(
        World(WorldParams(seed=1)),
        Route(np.array([[-30.0, 0.0], [30.0, 0.0]])),
        ScenarioParams(seed=2, minutes=2.0 / 60.0, fps=5.0, camera_scale=1 / 6, flight_id="f1"),
        out,
    )
    return out


@pytest.mark.parametrize("method", ["direct", "fast"])
def test_align_writes_frames_csv_and_the_store(
    cli, tiny_flight: Path, tmp_path: Path, method: str
) -> None:  # type: ignore[no-untyped-def]
    """Every frame gets a row in frames.csv and in the store's frames table."""
    db = tmp_path / "p.duckdb"
    csv_path = tmp_path / "frames.csv"
    code, out, err = cli(
        "align", tiny_flight, "--method", method, "--scale", "1.0", "--store", db, "--out", csv_path
    )
    assert code == 0, err
    assert out.startswith(f"10 frames aligned with {method}")
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("frame_idx,t,x_m,y_m,h_m,yaw_rad,H0")
    assert len(lines) == 11
    from skyquery.store import Catalog

    with Catalog.open(db, read_only=True) as cat:
        fr = cat.get_frames("f1")
    assert fr["frame_idx"].tolist() == list(range(10))
    assert set(fr["method"].tolist()) == {method}


def test_align_rejects_an_unknown_method(cli, tiny_flight: Path) -> None:  # type: ignore[no-untyped-def]
    """A method that does not exist is a user error (exit 2, one line)."""
    code, _, err = cli("align", tiny_flight, "--method", "magic")
    assert code == 2
    assert "--method must be one of fast, fast-no-flow, direct, ortho-sift, got 'magic'" in err


def test_fast_align_persists_global_groups_per_region(
    cli, tiny_flight: Path, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    """After a fast run the region's global groups are in the store and load back intact."""
    from skyquery.align import GlobalGroups
    from skyquery.store import Catalog
    from skyquery.store.groups import load_groups, save_groups

    db = tmp_path / "g.duckdb"
    code, _, err = cli(
        "align", tiny_flight, "--scale", "1.0", "--store", db, "--out", tmp_path / "f.csv"
    )
    assert code == 0, err
    with Catalog.open(db) as cat:
        cols = load_groups(cat, "simcity")
        assert cols is not None and len(cols["gid"]) > 0
        g = GlobalGroups.from_columns(cols)
        save_groups(cat, "simcity", g.to_columns())
        again = load_groups(cat, "simcity")
    assert again is not None
    assert np.array_equal(again["desc"], cols["desc"])
    assert np.allclose(again["x_m"], cols["x_m"])
