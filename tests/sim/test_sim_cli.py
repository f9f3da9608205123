"""``skyquery simulate``: every bad option is one error line before anything is written."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest

from skyquery.sim.simulate import LONG_RUN_MIN

ROOT = Path(__file__).resolve().parents[2]
WORLD = ROOT / "examples/worlds/city_small.json"
ROUTE = ROOT / "examples/worlds/routes/survey_200m.json"


def _snapshot(d: Path) -> dict[str, bytes | None]:
    return {
        p.relative_to(d).as_posix(): (p.read_bytes() if p.is_file() else None) for p in d.rglob("*")
    }


def _setup(tmp: Path) -> None:
    (tmp / "file.txt").write_text("mine")
    (tmp / "user").mkdir()
    (tmp / "user/notes.txt").write_text("mine")
    (tmp / "folder").mkdir()


BAD = [
    (["--world", "{tmp}/folder"], r"world file \(JSON or TOML\) for --world, got the folder"),
    (["--world", "{tmp}/missing.json"], r"expected a world file for --world, got .*does not exist"),
    (["--route", "{tmp}/folder"], r"route file \(JSON or TOML\) for --route, got the folder"),
    (["--seed", "-1"], r"expected --seed in \[0, 2147483647\], got -1"),
    (["--out", "{tmp}/file.txt"], r"expected a folder for --out, got the file"),
    (["--out", "{tmp}/file.txt/sub"], r"expected a folder for --out, got .* inside the file"),
    (["--out", "{tmp}/user"], r"1 entry that the simulator did not write; choose another --out"),
    (["--drones", "0"], r"expected --drones in \[1, 100\], got 0"),
    (["--drones", "-3"], r"expected --drones in \[1, 100\], got -3"),
    (["--drones", "101"], r"expected --drones in \[1, 100\], got 101"),
    (["--minutes", "0"], r"expected --minutes in \(0, 1440\], got 0"),
    (["--minutes", "-2"], r"expected --minutes in \(0, 1440\], got -2"),
    (["--minutes", "1e9"], r"expected --minutes in \(0, 1440\], got 1e\+09"),
    (["--minutes", "nan"], r"expected --minutes in \(0, 1440\], got nan"),
    (["--drones", "2", "--minutes", "0.2"], r"at least 0.5 for a fleet"),
    (["--scale", "0"], r"expected --scale in \[0.05, 2\], got 0"),
    (["--scale", "-1"], r"expected --scale in \[0.05, 2\], got -1"),
    (["--fps", "0"], r"expected --fps in \[1, 120\], got 0"),
    (["--fps", "1000"], r"expected --fps in \[1, 120\], got 1000"),
    (["--flight-id", "a/b"], r"expected --flight-id of 1-64 letters"),
]  # fmt: skip


@pytest.mark.parametrize(("args", "match"), BAD)
def test_bad_option_is_one_error_line_and_changes_nothing(
    cli,
    tmp_path: Path,
    args: list[str],
    match: str,  # type: ignore[no-untyped-def]
) -> None:
    """Each bad value exits 2 with one ``error:`` line and leaves the folder as it was."""
    import re

    _setup(tmp_path)
    before = _snapshot(tmp_path)
    opts = {"--world": str(WORLD), "--route": str(ROUTE), "--out": f"{tmp_path}/new"}
    extra = [a.format(tmp=tmp_path) for a in args]
    for k in list(opts):
        if k in extra:
            del opts[k]
    argv = ["simulate", *[x for kv in opts.items() for x in kv], "--minutes", "0.05", *extra]
    code, _, err = cli(*argv)
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert re.search(match, lines[0]), lines[0]
    assert _snapshot(tmp_path) == before


def test_fps_flight_id_and_force(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """--fps 10 gives 30 frames in 3 s and fps 10 in flight.json; --force replaces the flight."""
    base = ["simulate", "--world", WORLD, "--route", ROUTE, "--minutes", "0.05", "--fast"]
    code, out, err = cli(*base, "--fps", "10", "--flight-id", "mine-1", "--out", tmp_path / "f")
    assert code == 0, err
    assert "mine-1\t30 frames" in out
    meta = json.loads((tmp_path / "f/flight.json").read_text())
    assert (meta["id"], meta["fps"]) == ("mine-1", 10.0)
    code, _, err = cli(*base, "--out", tmp_path / "f")
    assert code == 2 and "pass --force to replace it" in err
    code, out, _ = cli(*base, "--fps", "5", "--out", tmp_path / "f", "--force")
    assert code == 0 and "15 frames" in out
    meta = json.loads((tmp_path / "f/flight.json").read_text())
    assert meta["fps"] == 5.0 and meta["id"].startswith("sim-")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]


def test_help_examples_are_single_pasteable_lines(cli) -> None:  # type: ignore[no-untyped-def]
    """Each example in --help is one whole line: it parses as a call with every needed option."""
    code, out, _ = cli("simulate", "--help")
    assert code == 0
    examples = [ln.strip() for ln in out.splitlines() if ln.strip().startswith("skyquery ")]
    assert len(examples) == 2
    for ex in examples:
        words = shlex.split(ex)
        assert "\\" not in ex and words[:2] == ["skyquery", "simulate"]
        assert {"--world", "--route", "--out"} <= set(words)
    assert f"runs over {LONG_RUN_MIN:g} minutes" in " ".join(out.split())
