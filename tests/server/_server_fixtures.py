"""Helpers of the server tests: a small store with known rows, an app, an in-process client."""

from __future__ import annotations

import shutil
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import shapely
from starlette.exceptions import StarletteDeprecationWarning

from media_helpers import write_test_video

__all__ = ["write_test_video"]
from skyquery.align.frames_table import FramesTable
from skyquery.flight.model import Flight, Telemetry
from skyquery.geo.camera import Intrinsics
from skyquery.geo.crs import Region
from skyquery.store.catalog import Catalog
from skyquery.store.ingest import ingest_flight

with warnings.catch_warnings():
    # Starlette deprecates its httpx-based TestClient in favour of a package we do not pin.
    warnings.simplefilter("ignore", StarletteDeprecationWarning)
    from fastapi.testclient import TestClient

TOKEN = "test-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
START_T = 1700000000.0
N_FRAMES = 20
REGION = Region("lot", 8.68, 50.11)
#: Image pixels (64 x 48) to world metres: the frame covers x 0..40, y 0..40 (top = north).
H_IMG_TO_WORLD = np.array([[40 / 64, 0.0, 0.0], [0.0, -40 / 48, 40.0], [0.0, 0.0, 1.0]])
PROGRAM = """\
cars = ObjectDetection(Video, 'car_model')
tracks = ObjectTracking(cars)
parked = Merge(Select(tracks, displacement < 3))
raw = ToMatrix(parked, Count, 10)
rates = TTLRates(raw, 3)
priorities = Aggregate(rates, Priority)
"""


@pytest.fixture(scope="session")
def video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real 64x48 H.264 video: 20 grey frames at 10 fps (frame i has value 10 i)."""
    return write_test_video(tmp_path_factory.mktemp("video") / "video.mp4", N_FRAMES, 10)


def add_flight(cat: Catalog, k: int, video: Path) -> None:
    """Flight ``f{k}`` an hour after the last: a car parked at (15, 15) and one driving east
    at 5 m/s along y = 30, in 20 aligned frames over a 40 m square."""
    fid, t0 = f"f{k}", START_T + 3600.0 * k
    flight = Flight(
        id=fid,
        drone="d1",
        region=REGION,
        camera=Intrinsics.from_fov(64, 48, 63.0),
        start_t=t0,
        fps=10.0,
    )
    s = np.arange(11, dtype=np.float64)
    tel = Telemetry.from_columns(
        t=t0 + 0.2 * s,
        lon=np.full(11, 8.68),
        lat=8e-6 * s + 50.11,
        alt_m=np.full(11, 60.0),
        yaw_deg=np.zeros(11),
    )
    ingest_flight(cat, flight, tel, video)
    f = np.arange(N_FRAMES)
    t = t0 + 0.1 * f
    foot = [shapely.box(0, 0, 40, 40)] * N_FRAMES
    H = np.repeat(H_IMG_TO_WORLD[None], N_FRAMES, axis=0)
    cat.put_frames(fid, FramesTable(frame_idx=f, t=t, footprint=foot, H_img_to_world=H))
    x = np.concatenate([np.full(N_FRAMES, 15.0), 2.0 + 0.5 * f])
    y = np.concatenate([np.full(N_FRAMES, 15.0), np.full(N_FRAMES, 30.0)])
    cat.put_detections(
        fid,
        {
            "frame_idx": np.concatenate([f, f]),
            "t": np.concatenate([t, t]),
            "cls": np.full(2 * N_FRAMES, "car"),
            "score": np.ones(2 * N_FRAMES),
            "xmin_m": x - 2.25,
            "ymin_m": y - 1.0,
            "xmax_m": x + 2.25,
            "ymax_m": y + 1.0,
            "model": np.full(2 * N_FRAMES, "car_model"),
        },
    )


def make_store(path: Path, n: int, video: Path) -> Path:
    """A store at ``path`` with flights f0..f{n-1}."""
    with Catalog.open(path) as cat:
        for k in range(n):
            add_flight(cat, k, video)
    return path


@pytest.fixture(scope="session")
def store_template(tmp_path_factory: pytest.TempPathFactory, video: Path) -> Path:
    """The two-flight store, made once per session (each test gets a copy)."""
    return make_store(tmp_path_factory.mktemp("store") / "p.duckdb", 2, video)


@pytest.fixture()
def store(tmp_path: Path, store_template: Path) -> Path:
    """A store with two flights (f0, f1) of known detections and frames."""
    return Path(shutil.copy(store_template, tmp_path / "p.duckdb"))


@pytest.fixture()
def client(store: Path) -> Iterator[TestClient]:
    """An in-process client of a server over ``store`` (token :data:`TOKEN`)."""
    from skyquery.server import create_app

    app = create_app(store, token=TOKEN, max_upload_bytes=2_000_000)
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c
    app.state.server.close()


def wait_job(client: TestClient, job_id: str, timeout_s: float = 60.0) -> dict:  # type: ignore[type-arg]
    """The job once it is final."""
    client.app.state.server.jobs.wait(job_id, timeout_s)  # type: ignore[attr-defined]
    return client.get(f"/api/jobs/{job_id}").json()["job"]  # type: ignore[no-any-return]
