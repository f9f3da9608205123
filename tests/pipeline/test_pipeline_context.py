"""The engine over the store: `skyquery check/run --store`, state kept in the store."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import shapely

from media_helpers import write_test_video
from skyquery.align.frames_table import FramesTable
from skyquery.engine.execute import STATE_PREFIX
from skyquery.errors import StoreError
from skyquery.flight.model import Flight, Telemetry
from skyquery.geo.camera import Intrinsics
from skyquery.geo.crs import Region
from skyquery.pipeline.context import StoreDetections, store_context
from skyquery.store.catalog import Catalog
from skyquery.store.ingest import ingest_flight
from skyquery.store.state import StoreState

START_T = 1700000000.0
N_FRAMES = 20
PROGRAM = """\
cars = ObjectDetection(Video, 'car_model')
tracks = ObjectTracking(cars)
parked = Merge(Select(tracks, displacement < 3))
raw = ToMatrix(parked, Count, 10)
"""


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real 64x48 H.264 video: 20 frames at 10 fps."""
    return write_test_video(tmp_path_factory.mktemp("video") / "video.mp4", N_FRAMES, 10)


def add_flight(cat: Catalog, k: int, video: Path) -> None:
    """Flight ``f{k}`` an hour after the last: a car parked at (15, 15) and one driving
    east at 5 m/s along y = 30, in 20 frames at 10 fps over a 40 m square."""
    fid, t0 = f"f{k}", START_T + 3600.0 * k
    flight = Flight(id=fid, drone="d1", region=Region("lot", 8.68, 50.11),
                    camera=Intrinsics.from_fov(64, 48, 63.0), start_t=t0, fps=10.0)  # fmt: skip
    s = np.arange(11, dtype=np.float64)
    tel = Telemetry.from_columns(t=t0 + 0.2 * s, lon=np.full(11, 8.68), lat=np.full(11, 50.11),
                                 alt_m=np.full(11, 60.0), yaw_deg=np.zeros(11))  # fmt: skip
    ingest_flight(cat, flight, tel, video)
    f = np.arange(N_FRAMES)
    t = t0 + 0.1 * f
    cat.put_frames(fid, FramesTable(frame_idx=f, t=t,
                                    footprint=[shapely.box(0, 0, 40, 40)] * N_FRAMES))  # fmt: skip
    x = np.concatenate([np.full(N_FRAMES, 15.0), 2.0 + 0.5 * f])
    y = np.concatenate([np.full(N_FRAMES, 15.0), np.full(N_FRAMES, 30.0)])
    ff = np.concatenate([f, f])
    cat.put_detections(fid, {
        "frame_idx": ff, "t": np.concatenate([t, t]), "cls": np.full(2 * N_FRAMES, "car"),
        "score": np.ones(2 * N_FRAMES), "xmin_m": x - 2.25, "ymin_m": y - 1.0,
        "xmax_m": x + 2.25, "ymax_m": y + 1.0, "model": np.full(2 * N_FRAMES, "car_model"),
    })  # fmt: skip


def make_store(path: Path, n: int, video: Path) -> Path:
    """A store at ``path`` with flights f0..f{n-1}."""
    with Catalog.open(path) as cat:
        for k in range(n):
            add_flight(cat, k, video)
    return path


def test_store_detections_serve_models_and_rows(tmp_path: Path, video: Path) -> None:
    """The store source lists groundtruth plus stored models and serves rows by frame."""
    with Catalog.open(make_store(tmp_path / "p.duckdb", 1, video)) as cat:
        src = StoreDetections(cat)
        assert list(src.models()) == ["groundtruth", "car_model"]
        d = src.detections("car_model", ["f0"])
        assert len(d) == 40 and d.frame_idx.tolist()[:4] == [0, 0, 1, 1]
        assert d.x_m[d.frame_idx == 0].tolist() == [15.0, 2.0]
        assert np.isnan(d.xmin_px).all()
        ctx = store_context(cat)
        assert ctx.bounds_m == (0.0, 0.0, 40.0, 40.0)
        assert len(ctx.footprints.footprints(["f0"])) == N_FRAMES


def test_store_state_round_trips_bytes(tmp_path: Path) -> None:
    """StoreState keeps the latest bytes per key in the catalog, across connections."""
    db = tmp_path / "s.duckdb"
    with Catalog.open(db) as cat:
        st = StoreState(cat)
        st.put("k", b"old")
        st.put("k", b"\x00new")
    with Catalog.open(db) as cat:
        assert StoreState(cat).get("k") == b"\x00new"
        assert StoreState(cat).get("other") is None


def test_run_store_processes_only_the_new_flight(cli, tmp_path: Path, video: Path) -> None:  # type: ignore[no-untyped-def]
    """A second run after a new ingest processes one flight and equals a fresh run."""
    prog = tmp_path / "parking.sky"
    prog.write_text(PROGRAM)
    db = make_store(tmp_path / "a.duckdb", 2, video)
    code, out, err = cli("run", prog, "--store", db, "--out", tmp_path / "o1")
    assert code == 0, err
    assert "processed 2 new flights (2 in all)" in err
    assert out.splitlines() == ["cars\tDetections\t80", "tracks\tSequences\t4",
                                "parked\tSequences\t1", "raw\tMatrix\t32"]  # fmt: skip
    with Catalog.open(db) as cat:
        add_flight(cat, 2, video)
        assert any(k.startswith(STATE_PREFIX) for k in StoreState(cat).keys())  # noqa: SIM118
    code, out, err = cli("run", prog, "--store", db, "--out", tmp_path / "o2")
    assert code == 0, err
    assert "processed 1 new flight (3 in all)" in err
    # The parked car is one merged sequence over the 3 flights: 3 x 20 detections.
    parked = pq.read_table(tmp_path / "o2" / "parked.parquet").to_pylist()
    assert [r["length"] for r in parked] == [60]
    raw = pq.read_table(tmp_path / "o2" / "raw.parquet")
    assert raw.num_rows == 48 and sorted(set(raw["value"].to_pylist())) == [0.0, 1.0]
    fresh = make_store(tmp_path / "b.duckdb", 3, video)
    code, _, err = cli("run", prog, "--store", fresh, "--out", tmp_path / "o3")
    assert "processed 3 new flights (3 in all)" in err
    for name in ("cars", "tracks", "parked", "raw"):
        # repr: NaN pixel boxes compare equal as text.
        a = repr(pq.read_table(tmp_path / "o2" / f"{name}.parquet").to_pylist())
        assert a == repr(pq.read_table(tmp_path / "o3" / f"{name}.parquet").to_pylist()), name
    code, _, err = cli("run", prog, "--store", db, "--out", tmp_path / "o4")
    assert "processed 0 new flights (3 in all)" in err


def test_check_store_resolves_models_and_imports(cli, tmp_path: Path, video: Path) -> None:  # type: ignore[no-untyped-def]
    """check --store accepts stored models, and locates unregistered models and missing files."""
    db = make_store(tmp_path / "c.duckdb", 1, video)
    good = tmp_path / "good.sky"
    good.write_text(PROGRAM)
    code, out, _ = cli("check", good, "--store", db)
    assert (code, out.strip()) == (0, "ok: 4 statements in 1 program")
    bad = tmp_path / "bad.sky"
    bad.write_text("cars = ObjectDetection(Video, 'car_modle')\n")
    code, _, err = cli("check", bad, "--store", db)
    assert code == 2
    assert err.splitlines()[0] == (
        f"error: {bad}:1:31: expected a registered detection model, "
        "got unregistered model 'car_modle'"
    )
    assert "car_model" in err
    imp = tmp_path / "imp.sky"
    imp.write_text("lanes = Import('cycling-lanes.png')\n")
    code, _, err = cli("check", imp, "--store", db)
    assert code == 2
    assert err.splitlines()[0] == (
        f"error: {imp}:1:16: expected an Import file 'cycling-lanes.png' in the program's "
        f"folder ({tmp_path}), found it in none"
    )
    code, _, err = cli("check", imp)
    assert code == 0


def _state(db: Path) -> dict[str, bytes]:
    with Catalog.open(db) as cat:
        st = StoreState(cat)
        return {k: st.get(k) or b"" for k in st.keys()}  # noqa: SIM118


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_run_store_failure_leaves_state_and_outputs_alone(
    cli, tmp_path: Path, video: Path, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    """A writer that fails mid-way leaves the store's state and --out as they were, and a
    rerun then processes the new flight."""
    from skyquery.engine import outputs

    prog = tmp_path / "parking.sky"
    prog.write_text(PROGRAM)
    db = make_store(tmp_path / "a.duckdb", 1, video)
    out = tmp_path / "out"
    code, _, err = cli("run", prog, "--store", db, "--out", out)
    assert code == 0, err
    with Catalog.open(db) as cat:
        add_flight(cat, 1, video)
    state0, files0 = _state(db), _files(out)
    real = outputs.write_frame
    calls: list[str] = []

    def failing(frame, name, fmt, folder, region):  # type: ignore[no-untyped-def]
        calls.append(name)
        if name == "parked":  # the third of four: some files are already written
            raise OSError(28, "No space left on device")
        real(frame, name, fmt, folder, region)

    monkeypatch.setattr(outputs, "write_frame", failing)
    code, _, err = cli("run", prog, "--store", db, "--out", out)
    assert code == 2 and "No space left on device" in err
    assert calls == ["cars", "tracks", "parked"]
    assert _state(db) == state0
    assert _files(out) == files0 and sorted(p.name for p in out.iterdir()) == sorted(
        [".skyquery-run.json", "cars.parquet", "tracks.parquet", "tracks.detections.parquet",
         "parked.parquet", "parked.detections.parquet", "raw.parquet"]
    )  # fmt: skip
    monkeypatch.setattr(outputs, "write_frame", real)
    code, _, err = cli("run", prog, "--store", db, "--out", out)
    assert code == 0, err
    assert "processed 1 new flight (2 in all)" in err
    assert [r["length"] for r in pq.read_table(out / "parked.parquet").to_pylist()] == [40]


def test_run_store_failed_commit_restores_the_outputs(
    cli, tmp_path: Path, video: Path, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    """When the state commit fails after the new files are in place, the old files return."""
    prog = tmp_path / "parking.sky"
    prog.write_text(PROGRAM)
    db = make_store(tmp_path / "a.duckdb", 1, video)
    out = tmp_path / "out"
    assert cli("run", prog, "--store", db, "--out", out)[0] == 0
    with Catalog.open(db) as cat:
        add_flight(cat, 1, video)
    state0, files0 = _state(db), _files(out)

    def broken(self, items):  # type: ignore[no-untyped-def]
        raise StoreError("store a.duckdb: commit failed: disk I/O error")

    monkeypatch.setattr(StoreState, "put_many", broken)
    code, _, err = cli("run", prog, "--store", db, "--out", out)
    assert code == 2 and "commit failed" in err
    assert _state(db) == state0 and _files(out) == files0


def test_run_store_finds_the_flights_layers_and_maps_models(
    cli, tmp_path: Path, video: Path
) -> None:  # type: ignore[no-untyped-def]
    """With --store, Import finds layers/ beside a stored flight's video, and --model serves
    a program's model name from a stored model; check --store takes the same --model."""
    import shutil
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "engine"))
    from _flight_dirs import LAYERS, write_layer

    own = tmp_path / "f0"
    own.mkdir()
    shutil.copy(video, own / "video.mp4")
    for name, mask in LAYERS.items():
        write_layer(own / "layers", name, mask)
    with Catalog.open(tmp_path / "p.duckdb") as cat:
        add_flight(cat, 0, own / "video.mp4")
    prog = tmp_path / "lanes.sky"
    prog.write_text("lanes = Import('cycling-lanes.png', cell=10)\n"
                    "cars = ObjectDetection(Video, 'my_cars')\n")  # fmt: skip
    code, _, err = cli("check", prog, "--store", tmp_path / "p.duckdb")
    assert code == 2 and "hint: use --model my_cars=groundtruth" in err
    code, out, err = cli("check", prog, "--store", tmp_path / "p.duckdb", "--model",
                         "my_cars=car_model")  # fmt: skip
    assert code == 0, err
    code, out, err = cli("run", prog, "--store", tmp_path / "p.duckdb", "--out", tmp_path / "o",
                         "--model", "my_cars=car_model")  # fmt: skip
    assert code == 0, err
    assert out.splitlines() == ["lanes\tMatrix\t16", "cars\tDetections\t40"]
    lanes = pq.read_table(tmp_path / "o" / "lanes.parquet").to_pylist()
    assert sorted((r["i"], r["j"]) for r in lanes if r["value"] == 1.0) == [
        (i, 3) for i in range(4)
    ]


def test_run_store_falls_back_to_the_regions_stored_layers(
    cli, tmp_path: Path, video: Path
) -> None:  # type: ignore[no-untyped-def]
    """An Import in neither the program's folder nor a flight's layers/ comes from the
    store's layers of the region."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "engine"))
    from _flight_dirs import LAYERS, write_layer

    layers = pytest.importorskip("skyquery.store.layers")
    src = tmp_path / "drawn"
    write_layer(src, "crosswalks", LAYERS["crosswalks"])
    db = make_store(tmp_path / "p.duckdb", 1, video)
    with Catalog.open(db) as cat:
        layers.store_flight_layers(cat, "lot", src)
    prog = tmp_path / "cw.sky"
    prog.write_text("cw = Import('crosswalks.png', cell=10)\n")
    code, _, err = cli("run", prog, "--store", db, "--out", tmp_path / "o")
    assert code == 0, err
    cw = pq.read_table(tmp_path / "o" / "cw.parquet").to_pylist()
    assert sorted((r["i"], r["j"]) for r in cw if r["value"] == 1.0) == [(1, 0), (1, 1)]
