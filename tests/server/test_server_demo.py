"""``skyquery demo`` served: the UI while the loop runs, until Ctrl-C; headless on request."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from skyquery.store.catalog import Catalog

#: The smallest demo loop: one drone, 30 s routes, no hover, 12x (as the demo's own test).
TINY = ["--drones", "1", "--minutes", "0.5", "--speedup", "12", "--dwell-s", "0"]
CLI = "import sys; from skyquery.cli.app import main; sys.exit(main(sys.argv[1:]))"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _line(proc: subprocess.Popen[str], starts: str, timeout_s: float) -> str:
    """The first stderr line of ``proc`` that starts with ``starts`` (AssertionError past
    ``timeout_s``, or when the process ends first)."""
    assert proc.stderr is not None
    deadline = time.monotonic() + timeout_s
    seen = []
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line and proc.poll() is not None:
            break
        seen.append(line)
        if line.startswith(starts):
            return line
    raise AssertionError(f"expected a line starting {starts!r}, got {''.join(seen)!r}")


def test_served_demo_runs_until_ctrl_c_then_exits_0(tmp_path: Path) -> None:
    """The demo prints its address and token, serves the city and the loop's drone while
    rounds land, and on SIGINT finishes its round, prints the summary and exits 0, leaving
    the store closed (it opens again read-write) with the loop's rows in it."""
    port = _free_port()
    out = tmp_path / "demo"
    env = {**os.environ, "SKYQUERY_TOKEN": "demo-token-0123456789"}
    env.pop("DEMO_HEADLESS", None)
    proc = subprocess.Popen(
        [sys.executable, "-c", CLI, "demo", "--out", str(out), "--port", str(port), *TINY],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        assert _line(proc, "SkyQuery demo:", 60).strip().endswith(f"http://127.0.0.1:{port}/")
        assert _line(proc, "token:", 5).strip() == "token: from $SKYQUERY_TOKEN"
        _line(proc, "serving the demo on", 60)
        base = f"http://127.0.0.1:{port}"
        assert [r["name"] for r in httpx.get(f"{base}/api/regions").json()["regions"]] == [
            "simcity"
        ]
        assert "<title>SkyQuery</title>" in httpx.get(base + "/").text
        line = _line(proc, "round 1:", 180)
        assert "1 flights landed" in line
        [drone] = httpx.get(f"{base}/api/drones").json()["drones"]
        assert drone["id"] == "d1"
        frames = httpx.get(f"{base}/api/dataframes").json()["dataframes"]
        assert {d["name"] for d in frames} >= {"raw", "priorities"}
        proc.send_signal(signal.SIGINT)
        stdout, _ = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0
    assert "SkyQuery demo:" in stdout and "flights processed" in stdout
    assert (out / "map_priorities.png").is_file()
    with Catalog.open(out / "skyquery.duckdb") as cat:  # no lock left behind
        assert cat.list_regions() == []  # video off: nothing ingested, the city attached


def test_demo_refuses_a_busy_port(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """``demo --port`` on a port in use: exit 2, one line, nothing written."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        code, _, err = cli("demo", "--out", tmp_path / "d", "--port", port, *TINY)
    assert code == 2
    assert err.startswith(f"error: expected a free port to serve on, got 127.0.0.1:{port} in use")
    assert err.count("\n") == 1
    assert not (tmp_path / "d").exists()


def test_demo_headless_from_the_environment(
    cli,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,  # type: ignore[no-untyped-def]
) -> None:
    """``DEMO_HEADLESS=1``: the fixed rounds, the summary and the maps, exit 0, no server."""
    monkeypatch.setenv("DEMO_HEADLESS", "1")
    code, out, err = cli("demo", "--out", tmp_path / "d", "--rounds", "1", *TINY)
    assert code == 0
    assert "SkyQuery demo: 1 rounds" in out and "web UI" not in err
    assert (tmp_path / "d" / "map_raw.png").is_file()
    assert not (tmp_path / "d" / "skyquery-server").exists()
