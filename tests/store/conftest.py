"""Fixtures for the store tests: a small real video, a flight, its telemetry, a catalog,
and a CLI process killed inside a store transaction."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from media_helpers import write_test_video as _make_video
from skyquery.flight.model import Flight, Telemetry
from skyquery.geo.camera import Intrinsics
from skyquery.geo.crs import Region
from skyquery.store.catalog import Catalog

START_T = 1700000000.0

#: The script that runs the CLI and kills it mid-transaction (see its docstring).
KILL_SCRIPT = Path(__file__).resolve().parent / "kill_mid_transaction.py"


@pytest.fixture(scope="session")
def video_2s(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real 64x48 H.264 video: 20 frames at 10 fps (2.0 s)."""
    return _make_video(tmp_path_factory.mktemp("video") / "video.mp4")


@pytest.fixture()
def flight() -> Flight:
    """The flight of tests/data/flightdir_basic."""
    return Flight(
        id="flightdir_basic",
        drone="sim-1",
        region=Region("demo", 8.68, 50.11),
        camera=Intrinsics.from_fov(64, 48, 63.0),
        start_t=START_T,
        fps=10.0,
    )


@pytest.fixture()
def telemetry() -> Telemetry:
    """The telemetry of tests/data/flightdir_basic: 11 samples over 2 s heading north."""
    k = np.arange(11, dtype=np.float64)
    return Telemetry.from_columns(
        t=START_T + 0.2 * k,
        lon=np.full(11, 8.68),
        lat=50.11 + 0.0001 * k,
        alt_m=np.full(11, 60.0),
        yaw_deg=9.0 * k,
        source="telemetry.csv",
    )


@pytest.fixture()
def cat() -> Iterator[Catalog]:
    """An in-memory catalog."""
    with Catalog.open(":memory:") as c:
        yield c


@pytest.fixture()
def flight_dir(tmp_path: Path, test_data: Path, video_2s: Path) -> Callable[[str], Path]:
    """Make a copy of tests/data/flightdir_basic (with the 2 s video) under ``tmp_path/name``."""

    def make(name: str = "flight") -> Path:
        d = tmp_path / name
        shutil.copytree(test_data / "flightdir_basic", d)
        shutil.copyfile(video_2s, d / "video.mp4")
        return d

    return make


@pytest.fixture()
def killed_cli() -> Callable[..., subprocess.CompletedProcess[str]]:
    """Run ``skyquery ARGS`` in a child process killed right after the store statement
    ``kill_after`` (an SQL prefix) runs in a transaction; returns the finished process.

    The child exits 75 and prints ``killed after '<sql>': telemetry=N flights=M`` (the
    rows its open transaction held) on stderr when the kill happened.
    """

    def run(kill_after: str, *args: str | Path) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, str(KILL_SCRIPT), kill_after, *map(str, args)],
            env=dict(os.environ),
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )

    return run
