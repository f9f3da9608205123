"""Ctrl-C and the bare command: exit codes and the one line a user sees."""

from __future__ import annotations

import sys
import types

import pytest

import skyquery.flight.telemetry as telemetry_pkg
from skyquery.cli import entry


def _interrupt(*_args: object, **_kwargs: object) -> None:
    raise KeyboardInterrupt


def test_ctrl_c_in_a_command_exits_130_with_one_line(cli, test_data, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Ctrl-C inside a command exits 130 (not 0) and prints one error line, no traceback."""
    monkeypatch.setattr(telemetry_pkg, "read_telemetry", _interrupt)
    code, out, err = cli("telemetry", test_data / "telemetry_basic.csv")
    assert code == 130
    assert out == ""
    assert err.strip().splitlines() == ["error: interrupted (Ctrl-C)"]


def test_ctrl_c_while_the_cli_imports_exits_130(monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    """Ctrl-C while the console script is still importing the CLI exits 130 with one line."""

    class _Importing(types.ModuleType):
        def __getattr__(self, name: str) -> object:
            raise KeyboardInterrupt

    monkeypatch.setitem(sys.modules, "skyquery.cli.app", _Importing("skyquery.cli.app"))
    with pytest.raises(SystemExit) as exc:
        entry.main()
    assert exc.value.code == 130
    assert capsys.readouterr().err == "error: interrupted (Ctrl-C)\n"


def test_bare_command_prints_help_not_an_error(cli) -> None:  # type: ignore[no-untyped-def]
    """`skyquery` alone prints the help on stdout and exits 0, with no `error:` prefix."""
    code, out, err = cli()
    assert code == 0
    assert out.startswith("Usage: skyquery")
    assert "simulate" in out and "error" not in err


def test_sigint_during_simulate_leaves_no_flight_directory(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A real SIGINT mid-simulate exits 130 with one line and leaves no folder, whole or partial."""
    import signal
    import subprocess
    import time
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    # A shell starts background jobs with SIGINT ignored, and the child would inherit that
    # (Ctrl-C must not reach a background job): a launcher gives it the default, as a
    # terminal's foreground command has, then execs the command (the default survives
    # exec). Not preexec_fn: forking a process with threads (an xdist worker after the
    # browser tests) and running Python before exec can deadlock the child.
    launcher = (
        "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
        "os.execv(sys.executable, [sys.executable, *sys.argv[1:]])"
    )
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            launcher,
            "-m",
            "skyquery.cli.entry",
            "simulate",
            "--world",
            str(root / "examples" / "worlds" / "city_small.json"),
            "--route",
            str(root / "examples" / "worlds" / "routes" / "survey_200m.json"),
            "--minutes",
            "5",
            "--scale",
            "0.1",
            "--out",
            str(tmp_path / "f"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    # Wait until the flight is being written (its hidden folder exists), then interrupt.
    while not any(tmp_path.glob(".f.partial-*")) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    assert any(tmp_path.glob(".f.partial-*")), "simulate never started writing"
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert [ln for ln in err.splitlines() if ln.strip()] == ["error: interrupted (Ctrl-C)"]
    assert list(tmp_path.iterdir()) == []
