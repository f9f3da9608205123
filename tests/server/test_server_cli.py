"""`skyquery serve`: options checked, the token printed, the API answering on 127.0.0.1."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest


@pytest.mark.parametrize(
    "args,message",
    [
        (["--port", "0"], "expected --port in 1..65535, got 0"),
        (["--port", "70000"], "expected --port in 1..65535, got 70000"),
        (["--max-upload-mb", "0"], "expected --max-upload-mb > 0, got 0.0"),
        (["--host", " "], "expected --host to name an address, got ' '"),
    ],
)
def test_bad_options_are_one_error_line(cli, tmp_path: Path, args: list[str], message: str) -> None:  # type: ignore[no-untyped-def]
    """Bad --port, --max-upload-mb or --host: exit 2, one error line, no store created."""
    code, _, err = cli("serve", "--store", tmp_path / "s.duckdb", *args)
    assert code == 2 and err.strip() == f"error: {message}"
    assert not (tmp_path / "s.duckdb").exists()


def test_store_that_is_a_folder_is_refused(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """--store naming a folder is a user error."""
    code, _, err = cli("serve", "--store", tmp_path)
    assert code == 2 and err.startswith("error: expected a store file at")


def test_help_has_an_example(cli) -> None:  # type: ignore[no-untyped-def]
    """`serve --help` shows an example command line."""
    code, out, _ = cli("serve", "--help")
    assert code == 0 and "skyquery serve --store project.duckdb --port 8080" in out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_serve_prints_a_token_that_the_api_accepts(tmp_path: Path) -> None:
    """Without $SKYQUERY_TOKEN a token is printed; reads need none, a write needs it."""
    port = _free_port()
    env = {k: v for k, v in os.environ.items() if k != "SKYQUERY_TOKEN"}
    err_path = tmp_path / "stderr.txt"
    with err_path.open("w") as err:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "skyquery.cli.app",
                "serve",
                "--store",
                str(tmp_path / "s.duckdb"),
                "--port",
                str(port),
            ],
            stderr=err,
            env=env,
        )
    try:
        base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 30
        while True:
            try:
                health = httpx.get(f"{base}/api/health", timeout=2)
                break
            except httpx.TransportError:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise
                time.sleep(0.1)
        assert health.json()["flights"] == 0
        # The lines are printed before the server starts listening.
        lines = err_path.read_text().splitlines()[:3]
        assert lines[0] == f"serving {tmp_path / 's.duckdb'} on http://127.0.0.1:{port}/"
        token = lines[1].removeprefix("token: ")
        assert lines[2] == f"open http://127.0.0.1:{port}/#token={token}"
        prog = {"name": "p", "source": "a = ConstRates()\n"}
        assert httpx.post(f"{base}/api/programs", json=prog, timeout=5).status_code == 401
        auth = {"Authorization": f"Bearer {token}"}
        r = httpx.post(f"{base}/api/programs", json=prog, headers=auth, timeout=5)
        assert r.status_code == 201 and r.json()["program"]["check"]["valid"] is True
    finally:
        proc.terminate()
        proc.wait(timeout=20)
