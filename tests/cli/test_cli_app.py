"""Tests for the CLI shell: version, help examples, the error convention."""

from __future__ import annotations

import subprocess
import sys

from skyquery import __version__
from skyquery.cli.app import app


def test_version(cli) -> None:  # type: ignore[no-untyped-def]
    """--version prints the package version and exits 0."""
    code, out, _ = cli("--version")
    assert code == 0 and out.strip() == f"skyquery {__version__}"


def test_every_command_has_an_example(cli) -> None:  # type: ignore[no-untyped-def]
    """Each registered command's --help shows an Example: block with a skyquery call."""
    import typer.main

    group = typer.main.get_command(app)
    names = sorted(group.commands)  # type: ignore[attr-defined]
    assert "demo" in names
    for name in names:
        code, out, _ = cli(name, "--help")
        assert code == 0, name
        assert "Example" in out and f"skyquery {name}" in out, name


def test_unknown_command_is_a_user_error(cli) -> None:  # type: ignore[no-untyped-def]
    """An unknown command prints one error line and exits 2."""
    code, _out, err = cli("flyy")
    assert code == 2
    assert err.startswith("error: ") and "flyy" in err
    assert "Traceback" not in err


def test_demo_command_runs(cli, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """skyquery demo runs the closed loop headless: a summary, the maps, exit 0."""
    code, out, _ = cli(
        "demo", "--headless", "--out", tmp_path / "d", "--rounds", "1", "--drones", "1",
        "--minutes", "0.5", "--speedup", "12", "--dwell-s", "0",
    )  # fmt: skip
    assert code == 0
    assert "SkyQuery demo: 1 rounds" in out and "flights processed" in out
    assert (tmp_path / "d" / "map_priorities.png").is_file()


def test_console_script_exit_code() -> None:
    """The installed entry point exits 2 on a user error, as a real shell sees it."""
    r = subprocess.run(
        [sys.executable, "-m", "skyquery.cli.app", "nope"], capture_output=True, text=True
    )
    assert r.returncode == 2 and r.stderr.startswith("error: ")
