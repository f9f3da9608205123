"""Tests for the demo: the closed loop headless, its summary and maps, its folder rules."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import skyquery.pipeline.demo as demo_mod
import skyquery.pipeline.preview as preview
from skyquery.errors import ParamError
from skyquery.pipeline.demo import MARKER, DemoParams, run_demo

#: The smallest loop: one drone, one 30 s route, no hover.
TINY = DemoParams(rounds=1, drones=1, minutes=0.5, speedup=12.0, dwell_s=0.0)


def test_demo_end_to_end(tmp_path: Path) -> None:
    """One round of the loop: one flight flown and processed, the three maps drawn."""
    import json

    s = run_demo(tmp_path / "demo", TINY)
    assert s.loop.rounds == 1 and s.loop.flights == 1 and s.loop.failed_missions == []
    assert s.loop.frames > 0 and s.loop.detections > 0
    st = json.loads((tmp_path / "demo" / "loop" / "loop.json").read_text())
    assert st["rounds_done"] == 1 and len(st["processed"]) == 1
    assert set(s.maps) == {"raw", "spots", "priorities"}
    for path in s.maps.values():
        with Image.open(path) as im:
            assert im.size == (800, 800)
    assert (tmp_path / "demo" / "skyquery.duckdb").is_file()
    assert (tmp_path / "demo" / MARKER).is_file()


def test_demo_replaces_its_folder(tmp_path: Path) -> None:
    """A rerun into a demo output replaces the demo's entries and keeps a user's file: the
    old loop is gone, not resumed (one round, not two)."""
    import json

    run_demo(tmp_path / "d", TINY)
    (tmp_path / "d" / "notes.txt").write_text("mine")
    s = run_demo(tmp_path / "d", TINY)
    assert (tmp_path / "d" / "notes.txt").read_text() == "mine"
    assert json.loads((tmp_path / "d" / "loop" / "loop.json").read_text())["rounds_done"] == 1
    assert s.loop.flights == 1


def _fake_run(out: Path, p: DemoParams, on_progress: object) -> str:
    """Stand-in for the demo's slow body: writes two of its entries."""
    (out / "loop").mkdir()
    (out / "loop" / "loop.json").write_bytes(b"new")
    (out / "map_raw.png").write_bytes(b"new")
    return "ran"


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (None for folders)."""
    return {
        str(q.relative_to(root)): (q.read_bytes() if q.is_file() else None)
        for q in sorted(root.rglob("*"))
    }


def test_demo_refuses_a_users_folder(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """``demo --out`` a folder holding a user's file: exit 2, one line, the file byte for byte."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_bytes(b"\\documentclass{article}\n\x00\xff")
    before = _snapshot(tmp_path)
    code, stdout, err = cli("demo", "--out", out, "--minutes", "0.05", "--dwell-s", "0")
    assert code == 2 and stdout == ""
    assert err == (
        f"error: expected an empty folder or a previous demo output at {out}, "
        "got a folder with 1 entry; choose another --out\n"
    )
    assert _snapshot(tmp_path) == before


def test_demo_refuses_the_working_folder_with_a_file(
    cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    """``demo --out .`` in a folder with two entries is refused and the folder is untouched."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "data.csv").write_text("a,b\n1,2\n")
    (tmp_path / "sub").mkdir()
    before = _snapshot(tmp_path)
    code, _, err = cli("demo", "--out", ".")
    assert code == 2
    assert "got a folder with 2 entries; choose another --out" in err
    assert err.count("\n") == 1
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("where", ["file", "inside_file"])
def test_demo_refuses_an_out_that_is_a_file(cli, tmp_path: Path, where: str) -> None:  # type: ignore[no-untyped-def]
    """``demo --out`` naming a file (or a path under one): exit 2, one line, nothing written."""
    f = tmp_path / "report.txt"
    f.write_text("keep")
    out = f if where == "file" else f / "demo"
    code, _, err = cli("demo", "--out", out)
    assert code == 2
    assert err.startswith("error: expected a folder for --out, got ") and err.count("\n") == 1
    assert _snapshot(tmp_path) == {"report.txt": b"keep"}


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("--seed", "-1"), "demo seed must be an integer in [0, 2**32), got -1"),
        (("--minutes", "0"), "demo minutes must be in (0, 60], got 0.0"),
        (("--fps", "0.5"), "demo fps must be in [1, 60], got 0.5"),
        (("--altitude", "-5"), "demo altitude_m must be in (0, 500], got -5.0"),
    ],
)
def test_demo_bad_numbers_write_nothing(
    cli, tmp_path: Path, args: tuple[str, ...], match: str
) -> None:  # type: ignore[no-untyped-def]
    """Negative, zero or out-of-range numbers: exit 2, one line, no --out folder made."""
    code, _, err = cli("demo", "--out", tmp_path / "d", *args)
    assert code == 2 and err == f"error: {match}\n"
    assert not (tmp_path / "d").exists()


def test_demo_replaces_only_its_entries(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """In a marked folder the old loop, store and maps go, a user's file stays, the marker
    stays."""
    monkeypatch.setattr(demo_mod, "_run", _fake_run)
    out = tmp_path / "d"
    out.mkdir()
    (out / MARKER).write_text("")
    (out / "loop").mkdir()
    (out / "loop" / "old.json").write_bytes(b"old")
    (out / "skyquery.duckdb").write_bytes(b"old store")
    (out / "map_priorities.png").write_bytes(b"old map")
    (out / "mine.txt").write_bytes(b"user")
    assert run_demo(out) == "ran"  # type: ignore[comparison-overlap]
    assert _snapshot(out) == {
        MARKER: (out / MARKER).read_bytes(),
        "loop": None,
        "loop/loop.json": b"new",
        "mine.txt": b"user",
        "map_raw.png": b"new",
    }


@pytest.mark.parametrize("exists", [False, True])
def test_demo_failure_leaves_nothing_behind(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, exists: bool
) -> None:
    """A run that fails half way (Ctrl-C here) removes what it wrote, and a folder it made."""

    def interrupted(out: Path, p: DemoParams, on_progress: object) -> None:
        _fake_run(out, p, on_progress)
        raise KeyboardInterrupt

    monkeypatch.setattr(demo_mod, "_run", interrupted)
    out = tmp_path / "new" / "d"
    if exists:
        out.mkdir(parents=True)
    with pytest.raises(KeyboardInterrupt):
        run_demo(out)
    assert _snapshot(tmp_path) == ({"new": None, "new/d": None} if exists else {})


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"minutes": 0.0}, r"minutes must be in \(0, 60\], got 0.0"),
        ({"fps": 100.0}, r"fps must be in \[1, 60\], got 100.0"),
        ({"camera_scale": 2.0}, r"camera_scale must be in \[0.05, 1\], got 2.0"),
    ],
)
def test_demo_params(kwargs: dict, match: str) -> None:  # type: ignore[type-arg]
    """Out-of-range demo settings are rejected with the bad value."""
    with pytest.raises(ParamError, match=match):
        DemoParams(**kwargs)


def _rgb(colour: str) -> np.ndarray:
    """A ``#rrggbb`` colour as three 0..255 numbers."""
    return np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)], dtype=float)


def test_map_tracks_do_not_share_a_layers_colour() -> None:
    """The GPS track and footprints are far (> 100 in RGB) from every layer's colour."""
    layer_colours = [
        str(st[k]) for st in preview.LAYER_STYLE.values() for k in ("fc", "ec") if st[k] != "none"
    ]
    for mine in (preview.GPS_TRACK_COLOUR, preview.FOOTPRINT_COLOUR):
        dist = min(float(np.linalg.norm(_rgb(mine) - _rgb(c))) for c in layer_colours)
        assert dist > 100, (mine, dist)
    lanes = _rgb(str(preview.LAYER_STYLE["cycle_lanes"]["fc"]))
    assert np.linalg.norm(_rgb(preview.GPS_TRACK_COLOUR) - lanes) > 150


def test_png_legends_name_footprints_and_box_colours(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The map's legend has the footprint and cycle lane; the frame's has each class's colour."""
    from matplotlib.colors import to_hex
    from shapely.geometry import box

    from skyquery.sim.world import World, WorldParams

    figs: list = []  # type: ignore[type-arg]
    monkeypatch.setattr(preview.plt, "close", figs.append)
    track = np.array([[0.0, 0.0], [10.0, 5.0]])
    preview.world_map_png(
        World(WorldParams(seed=7)).plan,
        tmp_path / "m.png",
        true_xy_m=track,
        gps_xy_m=track + 1.0,
        footprints_m=[box(0, 0, 20, 10), box(5, 0, 25, 10)],
    )
    image = np.zeros((300, 400, 3), np.uint8)
    boxes = np.array([[1.0, 1.0, 9.0, 9.0], [20.0, 5.0, 30.0, 15.0], [40, 2, 50, 12]])
    preview.frame_boxes_png(image, boxes, ["car", "car", "hazard"], tmp_path / "f.png")
    map_legend, frame_legend = (f.axes[0].get_legend() for f in figs)
    labels = [t.get_text() for t in map_legend.get_texts()]
    assert labels.count("camera footprint") == 1  # one entry, however many footprints
    assert {"cycle lane", "true track", "GPS track", "landing pad"} <= set(labels)
    got = {
        t.get_text(): to_hex(h.get_edgecolor())
        for t, h in zip(frame_legend.get_texts(), frame_legend.legend_handles, strict=True)
    }
    assert got == {"car (2)": "#00e5ff", "pedestrian (0)": "#ff2dd4", "hazard (1)": "#ffff00"}
    assert (tmp_path / "m.png").stat().st_size > 0 and (tmp_path / "f.png").stat().st_size > 0
