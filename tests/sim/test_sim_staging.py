"""Flight directories appear whole or not at all; --out never replaces a user's folder."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from skyquery.errors import ParamError
from skyquery.sim import scenario
from skyquery.sim.drone import DroneParams, Route
from skyquery.sim.fleet import FleetParams, run_fleet
from skyquery.sim.outdir import check_out_dir
from skyquery.sim.render import Renderer
from skyquery.sim.scenario import ScenarioParams, run_flight
from skyquery.sim.world import World, WorldParams

ROUTE = Route(np.array([[-40.0, -20.0], [40.0, -20.0]]))
TINY = ScenarioParams(seed=2, minutes=0.05, camera_scale=0.1, drone=DroneParams(alt_m=15.0))


@pytest.fixture(scope="module")
def world() -> World:
    """The procedural city of seed 3."""
    return World(WorldParams(seed=3))


def _interrupt_at_frame(monkeypatch: pytest.MonkeyPatch, k: int) -> list[int]:
    """Make the renderer raise KeyboardInterrupt (a Ctrl-C) on its k-th frame."""
    calls: list[int] = []
    real = Renderer.render

    def render(self: Renderer, *args: object, **kw: object) -> object:
        calls.append(1)
        if len(calls) == k:
            raise KeyboardInterrupt
        return real(self, *args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(Renderer, "render", render)
    return calls


def _tree(d: Path) -> dict[str, bytes]:
    return {p.relative_to(d).as_posix(): p.read_bytes() for p in d.rglob("*") if p.is_file()}


def test_ctrl_c_mid_flight_leaves_no_folder(
    world: World, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A KeyboardInterrupt at frame 30 of 90 leaves nothing at OUT and no partial folder."""
    calls = _interrupt_at_frame(monkeypatch, 30)
    with pytest.raises(KeyboardInterrupt):
        run_flight(world, ROUTE, TINY, tmp_path / "runs" / "OUT")
    assert len(calls) == 30
    assert list((tmp_path / "runs").iterdir()) == []


def test_ctrl_c_while_replacing_keeps_the_old_flight(
    world: World, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Interrupting a --force re-simulation leaves the previous flight byte for byte."""
    out = tmp_path / "OUT"
    run_flight(world, ROUTE, TINY, out)
    before = _tree(out)
    _interrupt_at_frame(monkeypatch, 10)
    with pytest.raises(KeyboardInterrupt):
        run_flight(world, ROUTE, TINY, out, overwrite=True)
    assert _tree(out) == before
    assert [p.name for p in tmp_path.iterdir()] == ["OUT"]


def test_ctrl_c_in_a_fleet_leaves_no_folder(world: World, tmp_path: Path) -> None:
    """A KeyboardInterrupt after the first sortie leaves no fleet folder and no partial."""
    px, py = world.pad_center_m
    route = Route(np.array([[px, py], [px + 40.0, py]]))
    fp = FleetParams(seed=1, n_drones=2, hours=1 / 60, stagger_minutes=0.25, fps=5.0)
    done: list[int] = []

    def stop(k: int, n: int) -> None:
        done.append(k)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_fleet(world, [route], fp, tmp_path / "fleet", on_flight=stop)
    assert done == [1]
    assert list(tmp_path.iterdir()) == []


def test_cli_ctrl_c_leaves_nothing_on_disk(
    cli,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,  # type: ignore[no-untyped-def]
) -> None:
    """``skyquery simulate --fast`` interrupted at frame 5 writes nothing under --out's parent."""
    root = Path(__file__).resolve().parents[2] / "examples/worlds"
    calls: list[int] = []
    real = scenario.object_boxes_px

    def boxes(*args: Any) -> Any:
        calls.append(1)
        if len(calls) == 5:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(scenario, "object_boxes_px", boxes)
    args = ["simulate", "--world", root / "city_small.json", "--route"]
    args += [root / "routes/survey_200m.json", "--minutes", "0.05", "--fast"]
    try:
        code, _, _ = cli(*args, "--out", tmp_path / "sim1")
    except KeyboardInterrupt:
        code = 130
    assert code != 0 and len(calls) == 5
    assert list(tmp_path.iterdir()) == []


def test_out_rules(world: World, tmp_path: Path) -> None:
    """A file, a user's folder, or a sim output without overwrite is refused before writing."""
    (tmp_path / "file").write_text("mine")
    user = tmp_path / "user"
    user.mkdir()
    (user / "notes.txt").write_text("mine")
    cases = [
        (tmp_path / "file", False, r"expected a folder for --out, got the file"),
        (tmp_path / "file" / "sub", False, r"inside the file"),
        (user, True, r"1 entry that the simulator did not write"),
    ]
    for out, overwrite, match in cases:
        with pytest.raises(ParamError, match=match):
            run_flight(world, ROUTE, TINY, out, overwrite=overwrite)
    assert (user / "notes.txt").read_text() == "mine" and sorted(user.iterdir()) == [
        user / "notes.txt"
    ]
    sim = tmp_path / "sim"
    p = ScenarioParams(seed=2, minutes=0.05, render=False, flight_id="a1")
    run_flight(world, ROUTE, p, sim)
    with pytest.raises(ParamError, match=r"previous simulator output .*pass --force"):
        check_out_dir(sim)
    (sim / "mine.txt").write_text("mine")
    with pytest.raises(ParamError, match=r"got 'mine.txt' as well"):
        check_out_dir(sim, overwrite=True)
    (sim / "mine.txt").unlink()
    res = run_flight(world, ROUTE, ScenarioParams(seed=3, minutes=0.05, render=False), sim,
                     overwrite=True)  # fmt: skip
    meta = json.loads((sim / "flight.json").read_text())
    assert meta["id"] == res.flight_id != "a1" and meta["extra"]["simulator"]["seed"] == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "sim", "user"]


def test_current_folder_is_refused(
    world: World, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """--out . (even empty) is refused: renaming over the working folder would strand the shell."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ParamError, match=r"which is \(or holds\) the current folder"):
        run_flight(world, ROUTE, TINY, Path("."))
    assert list(tmp_path.iterdir()) == []


def test_empty_existing_folder_is_used(world: World, tmp_path: Path) -> None:
    """An empty --out folder is filled (the pytest tmp_path case), and keeps normal modes."""
    out = tmp_path / "empty"
    out.mkdir()
    run_flight(world, ROUTE, ScenarioParams(seed=2, minutes=0.05, render=False), out)
    assert (out / "groundtruth/poses.csv").is_file()
    ref = tmp_path / "ref"
    ref.mkdir()
    assert out.stat().st_mode == ref.stat().st_mode
