"""``skyquery align`` on a tiny simulated flight directory."""

from __future__ import annotations

import csv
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
    csv_path = tmp_path / "a" / "frames.csv"
    code, out, err = cli(
        "align", tiny_flight, "--method", method, "--scale", "1.0", "--store", db,
        "--out", tmp_path / "a",
    )  # fmt: skip
    assert code == 0, err
    assert out.startswith(f"10 frames aligned with {method}")
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("frame_idx,t,x_m,y_m,h_m,yaw_rad,H0")
    assert len(lines) == 11
    from skyquery.store import Catalog

    with Catalog.open(db, read_only=True) as cat:
        fr = cat.get_frames("f1")
    assert fr.frame_idx.tolist() == list(range(10))
    assert fr.method is not None and set(fr.method.tolist()) == {method}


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
        "align", tiny_flight, "--scale", "1.0", "--store", db, "--out", tmp_path / "f"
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


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (None for folders)."""
    return {
        str(q.relative_to(root)): (q.read_bytes() if q.is_file() else None)
        for q in sorted(root.rglob("*"))
    }


def test_align_never_writes_into_the_flight(
    cli, tiny_flight: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    """Without --out, frames.csv goes to ./f1-align; the flight directory is byte for byte."""
    before = _snapshot(tiny_flight)
    monkeypatch.chdir(tmp_path)
    code, out, err = cli("align", tiny_flight, "--method", "direct", "--scale", "1.0")
    assert code == 0, err
    assert f"wrote {Path('f1-align') / 'frames.csv'}" in out
    assert len((tmp_path / "f1-align" / "frames.csv").read_text().splitlines()) == 11
    assert _snapshot(tiny_flight) == before
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["f1-align", "frames.csv"]


def test_align_reports_its_error_against_the_true_poses(
    cli, tiny_flight: Path, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    """A simulated flight: the summary's median/p90 are those of the frames vs groundtruth."""
    from skyquery.align.metrics import read_true_poses, truth_error
    from skyquery.align.types import FramePose
    from skyquery.flight import read_flight_dir

    code, out, err = cli(
        "align", tiny_flight, "--method", "direct", "--scale", "1.0", "--out", tmp_path / "a"
    )
    assert code == 0, err
    line = out.strip().splitlines()[-1]
    # Recompute from frames.csv: the same errors, to the printed two decimals.
    with open(tmp_path / "a" / "frames.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    frames = [
        FramePose(
            frame_idx=int(r["frame_idx"]), t=float(r["t"]),
            H_img_to_world=np.array([float(r[f"H{i}"]) for i in range(9)]).reshape(3, 3),
            pose=None, quality=1.0, reason="ok", method="direct",
        )
        for r in rows
    ]  # fmt: skip
    fd = read_flight_dir(tiny_flight)
    e = truth_error(fd.flight.camera, frames, read_true_poses(tiny_flight / "groundtruth"))
    assert e.n_frames == 10
    # Direct georeferencing carries the simulated GPS bias (1.5 m per axis): metres.
    assert 0.1 < e.median_m < 6.0
    assert line == (
        f"error vs true poses: median {e.median_m:.2f} m, p90 {e.p90_m:.2f} m (10 frames)"
    )


@pytest.mark.parametrize("where", ["file", "inside_flight", "flight"])
def test_align_refuses_a_bad_out(cli, tiny_flight: Path, tmp_path: Path, where: str) -> None:  # type: ignore[no-untyped-def]
    """--out naming a file, the flight or a folder in it: exit 2, one line, nothing written."""
    f = tmp_path / "notes.txt"
    f.write_text("keep")
    out = {"file": f, "inside_flight": tiny_flight / "aligned", "flight": tiny_flight}[where]
    before = _snapshot(tiny_flight)
    code, stdout, err = cli("align", tiny_flight, "--method", "direct", "--out", out)
    assert code == 2 and stdout == ""
    assert err.startswith("error: expected ") and err.count("\n") == 1
    assert _snapshot(tiny_flight) == before and f.read_text() == "keep"
