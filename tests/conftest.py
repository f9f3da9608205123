"""Shared fixtures: the real data beside the project, and a CLI runner."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TEST_DATA = Path(__file__).resolve().parent / "data"


def _shared_data_dir() -> Path:
    env = os.environ.get("SKYQUERY_SHARED_DATA")
    return Path(env) if env else ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` (or ``$SKYQUERY_SHARED_DATA``); skips the test when absent."""
    d = _shared_data_dir()
    if not d.is_dir():
        pytest.skip(f"real data not found at {d} (set SKYQUERY_SHARED_DATA)")
    return d


@pytest.fixture(scope="session")
def test_data() -> Path:
    """The tiny inputs in ``tests/data``."""
    return TEST_DATA


@pytest.fixture()
def cli(capsys: pytest.CaptureFixture[str]):  # type: ignore[no-untyped-def]
    """Run ``skyquery ARGS``; returns ``(exit_code, stdout, stderr)``."""
    from skyquery.cli.app import main

    def run(*args: str) -> tuple[int, str, str]:
        capsys.readouterr()
        code = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return code, out, err

    return run
