"""``skyquery process``: every stage in one command, resumable, the same on every executor.

Known answers: the stages run one by one (``skyquery align --store``, ``skyquery detect
run``, ``skyquery run --store``) give the tables ``process`` must give; an uninterrupted
run gives the tables a killed-and-resumed one must give; the in-process run gives the
tables a process pool and Ray must give.
"""

from __future__ import annotations

import json
import random
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pyarrow.parquet as pq
import pytest

from skyquery.errors import NotFoundError, ParamError
from skyquery.pipeline.executors import make_executor
from skyquery.pipeline.process import ProcessParams, process_flights
from skyquery.sim import Route, ScenarioParams, World, WorldParams, run_flight

PROGRAM = """\
cars = ObjectDetection(Video, 'car_model')
car_traj = ObjectTracking(cars)
stopped = Select(car_traj, displacement < 3)
raw = ToMatrix(stopped, Count, 16)
"""
NAMES = ("cars", "car_traj", "stopped", "raw")


def _flight(world: World, k: int, out: Path, seconds: float = 4.0) -> Path:
    """A short pass along y = -10 + 5k m over the city, flight id f<k>."""
    run_flight(
        world,
        Route(np.array([[-30.0, -10.0 + 5 * k], [30.0, -10.0 + 5 * k]])),
        ScenarioParams(seed=10 + k, minutes=seconds / 60.0, fps=5.0, camera_scale=1 / 6,
                       flight_id=f"f{k}", start_t=1715695200.0 + 600.0 * k),
        out,
    )  # fmt: skip
    return out


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Three 4 s flights of the same region (world seed 1)."""
    root = tmp_path_factory.mktemp("process")
    world = World(WorldParams(seed=1))
    return [_flight(world, k, root / f"f{k}") for k in range(3)]


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The classical detector (background subtraction): a model directory with no weights."""
    from skyquery.detect.baselines import background_model

    return background_model(tmp_path_factory.mktemp("models") / "bg", "car", (4.5, 1.9), 0.3)


@pytest.fixture()
def program(tmp_path: Path) -> Path:
    p = tmp_path / "cars.sky"
    p.write_text(PROGRAM)
    return p


def _register(store: Path, model_dir: Path) -> None:
    from skyquery.store import Catalog
    from skyquery.store.models import register_model

    with Catalog.open(store) as cat:
        register_model(cat, "car_model", model_dir, "car")


def _tables(store: Path, out: Path | None) -> dict[str, Any]:
    """Every table the stages write (created times left out) and the output files."""
    con = duckdb.connect(str(store), read_only=True)
    try:
        got: dict[str, Any] = {
            "flights": con.sql(
                "SELECT id, region, content_hash, status FROM flights ORDER BY id"
            ).fetchall(),
            "frames": con.sql("SELECT * FROM frames ORDER BY ALL").fetchall(),
            "groups": con.sql("SELECT * FROM global_groups ORDER BY ALL").fetchall(),
            "detections": con.sql("SELECT * FROM detections ORDER BY id").fetchall(),
        }
        tables = {r[0] for r in con.sql("SHOW TABLES").fetchall()}
        if "process_stages" in tables:
            got["stages"] = con.sql(
                "SELECT flight_id, stage, key FROM process_stages ORDER BY ALL"
            ).fetchall()
    finally:
        con.close()
    if out is not None:
        for n in NAMES:
            rows = pq.read_table(out / f"{n}.parquet").to_pylist()
            # NaN != NaN: written as a string, so that equal tables compare equal.
            got[n] = [{k: "nan" if isinstance(v, float) and v != v else v for k, v in r.items()}
                      for r in rows]  # fmt: skip
    return got


def test_process_equals_the_stages_run_one_by_one(
    cli, flights: list[Path], model_dir: Path, program: Path, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    """align --store per flight, detect run per flight, then run --store: the same tables,
    detection ids included, as one process command."""
    one = tmp_path / "one.duckdb"
    _register(one, model_dir)
    for f in flights:
        code, _, err = cli("align", f, "--store", one, "--out", tmp_path / f"align-{f.name}")
        assert code == 0, err
    for f in flights:
        code, _, err = cli("detect", "run", f.name, "--model", "car_model", "--store", one,
                           "--threads", "1")  # fmt: skip
        assert code == 0, err
    code, _, err = cli("run", program, "--store", one, "--out", tmp_path / "out-one")
    assert code == 0, err

    both = tmp_path / "process.duckdb"
    _register(both, model_dir)
    code, out, err = cli("process", *flights, "--store", both, "--program", program,
                         "--out", tmp_path / "out-process")  # fmt: skip
    assert code == 0, err
    assert out.splitlines()[:3] == [
        f"f{k}: ingest done, align done, detect done, engine done" for k in range(3)
    ]
    a = _tables(one, tmp_path / "out-one")
    b = _tables(both, tmp_path / "out-process")
    marks = (("align", "fast"), ("detect", "car_model"))
    assert b.pop("stages") == [(f"f{k}", s, key) for k in range(3) for s, key in marks]
    assert len(a["detections"]) > 100 and len(a["frames"]) == 60
    assert a == b
    # The detection jobs' parts were read into the store and removed, folder and all.
    assert not (tmp_path / ".process.duckdb.spill").exists()


def test_a_second_run_finds_everything_done(
    cli, flights: list[Path], program: Path, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    """Ground-truth detections (no detector stage): a rerun changes no row."""
    store, out = tmp_path / "s.duckdb", tmp_path / "out"
    args = ("process", *flights, "--store", store, "--program", program, "--out", out,
            "--model", "car_model=groundtruth")  # fmt: skip
    code, _, err = cli(*args)
    assert code == 0, err
    first = _tables(store, out)
    code, text, err = cli(*args)
    assert code == 0, err
    assert text.splitlines()[0] == "f0: ingest already, align already, engine done"
    assert "0 new flights (3 in all)" in text
    assert _tables(store, out) == first
    assert len(first["cars"]) > 100 and first["detections"] == []


#: Runs ``skyquery process`` and SIGKILLs itself at its N-th store transaction, just before
#: its COMMIT (``before``) or just after it (``after``); N = 0 runs to the end and prints
#: the number of transactions.
KILLER = """\
import atexit, os, signal, sys
from contextlib import contextmanager
from skyquery.cli.app import main
from skyquery.store.catalog import Catalog

n, when = int(sys.argv[1]), sys.argv[2]
count = [0]
original = Catalog.transaction

@contextmanager
def transaction(self, outer=None):
    if outer is not None:
        with original(self, outer) as cur:
            yield cur
        return
    count[0] += 1
    with original(self) as cur:
        yield cur
        if count[0] == n and when == "before":
            os.kill(os.getpid(), signal.SIGKILL)
    if count[0] == n and when == "after":
        os.kill(os.getpid(), signal.SIGKILL)

Catalog.transaction = transaction
atexit.register(lambda: print("transactions", count[0], file=sys.stderr))
sys.exit(main(sys.argv[3:]))
"""


def test_killed_at_random_points_it_carries_on(
    flights: list[Path], model_dir: Path, program: Path, tmp_path: Path
) -> None:
    """SIGKILL at three seeded random store transactions (before or after each COMMIT),
    each time running again, then to the end: every table and output equals an
    uninterrupted run's."""
    killer = tmp_path / "killer.py"
    killer.write_text(KILLER)

    def run(n: int, when: str, store: Path, out: Path) -> subprocess.CompletedProcess[str]:
        args = ["process", *map(str, flights), "--store", str(store), "--program",
                str(program), "--out", str(out)]  # fmt: skip
        return subprocess.run([sys.executable, str(killer), str(n), when, *args],
                              capture_output=True, text=True)  # fmt: skip

    ref_store, ref_out = tmp_path / "ref.duckdb", tmp_path / "ref-out"
    _register(ref_store, model_dir)
    full = run(0, "-", ref_store, ref_out)
    assert full.returncode == 0, full.stderr
    total = int(full.stderr.strip().splitlines()[-1].split()[-1])
    assert total >= 9  # 3 ingests, 3 alignments, 3 detections, the engine's commit, ...
    ref = _tables(ref_store, ref_out)

    store, out = tmp_path / "k.duckdb", tmp_path / "k-out"
    _register(store, model_dir)
    rng = random.Random(5)
    for _ in range(3):
        n, when = rng.randint(1, total), rng.choice(["before", "after"])
        killed = run(n, when, store, out)
        # Killed, unless the work left needs fewer transactions than n.
        assert killed.returncode in (-signal.SIGKILL, 0), killed.stderr
    done = run(0, "-", store, out)
    assert done.returncode == 0, done.stderr
    assert _tables(store, out) == ref


@pytest.mark.parametrize("kind", ["processes", "ray"])
def test_every_executor_writes_the_same_tables(
    kind: str, flights: list[Path], model_dir: Path, program: Path, tmp_path: Path
) -> None:
    """A process pool and a local Ray (2 CPUs) write what the in-process run writes:
    alignments, detections (ids included) and the programs' outputs.

    Each run is ``skyquery process`` in a fresh interpreter, as a user runs it: Ray started
    from inside a pytest-xdist worker re-runs the worker's own command line for a child and
    waits on it for ever.
    """
    if kind == "ray":
        pytest.importorskip("ray")
    results = []
    for k in ("inprocess", kind):
        store, out = tmp_path / f"{k}.duckdb", tmp_path / f"{k}-out"
        _register(store, model_dir)
        extra = {"inprocess": [], "processes": ["--processes"], "ray": ["--ray", "auto"]}[k]
        cmd = [sys.executable, "-m", "skyquery.cli.entry", "process", *map(str, flights),
               "--store", str(store), "--program", str(program), "--out", str(out),
               "--workers", "2", *extra]  # fmt: skip
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        lines = done.stdout.splitlines()
        assert lines[:3] == [
            f"f{n}: ingest done, align done, detect done, engine done" for n in range(3)
        ]
        assert lines[3].startswith("programs: 3 new flights (3 in all)")
        results.append(_tables(store, out))
    assert results[0] == results[1]
    assert len(results[0]["frames"]) == 60 and len(results[0]["detections"]) > 100


def test_a_bad_flight_stops_alone(cli, flights: list[Path], program: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A corrupt video and a flight of another region each stop with one error line; the
    good flights' rows are those of a run without them."""
    corrupt = tmp_path / "corrupt"
    shutil.copytree(flights[1], corrupt)
    video = corrupt / "video.mp4"
    video.write_bytes(video.read_bytes()[:2000])
    other = tmp_path / "other"  # the same video and telemetry, said to be elsewhere
    shutil.copytree(flights[1], other)
    meta = json.loads((other / "flight.json").read_text())
    meta["id"] = "f7"
    meta["region"] = {"lat": 40.4406, "lon": -79.9959, "name": "pittsburgh"}
    (other / "flight.json").write_text(json.dumps(meta))
    store, out = tmp_path / "s.duckdb", tmp_path / "out"
    code, text, err = cli("process", flights[0], corrupt, other, flights[2], "--store", store,
                          "--program", program, "--out", out,
                          "--model", "car_model=groundtruth")  # fmt: skip
    assert code == 2
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(errors) == 2, err
    assert str(corrupt) in errors[0]
    assert "expected a flight of region" in errors[1] and str(other) in errors[1]
    assert [ln.split(":")[0] for ln in text.splitlines()[:2]] == ["f0", "f2"]

    alone, alone_out = tmp_path / "alone.duckdb", tmp_path / "alone-out"
    code, _, err = cli("process", flights[0], flights[2], "--store", alone, "--program",
                       program, "--out", alone_out, "--model", "car_model=groundtruth")  # fmt: skip
    assert code == 0, err
    assert _tables(store, out) == _tables(alone, alone_out)


def test_an_unregistered_model_stops_before_any_write(flights: list[Path], tmp_path: Path) -> None:
    """A program naming a model the store lacks: one error, and no flight stored."""
    from skyquery.engine import parse_project
    from skyquery.store import Catalog

    store = tmp_path / "s.duckdb"
    project = parse_project([("cars.sky", PROGRAM)])
    with pytest.raises(NotFoundError, match=r"expected model 'car_model' .* registered"):
        process_flights(flights, store, project=project, out=tmp_path / "out")
    with Catalog.open(store) as cat:
        assert cat.list_flights() == []


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"method": "sift"}, "expected --align in fast, fast-no-flow, direct, ortho-sift"),
        ({"scale": 0.0}, r"expected --scale in \(0, 2\], got 0"),
        ({"scale": float("nan")}, r"expected --scale as a number in \(0, 2\]"),
        ({"align_sample_fps": -1.0}, "expected --align-sample-fps > 0, got -1"),
        ({"detect_batch": 0}, "expected a detector batch >= 1, got 0"),
    ],
)
def test_bad_parameters_are_one_line_errors(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ParamError, match=message):
        ProcessParams(**kwargs)


def test_bad_executors_are_one_line_errors() -> None:
    with pytest.raises(ParamError, match="expected an executor in inprocess, processes, ray"):
        make_executor("threads")
    with pytest.raises(ParamError, match="expected workers >= 0"):
        make_executor("processes", workers=-2)


def test_a_registered_model_that_found_nothing_is_still_a_model(
    flights: list[Path], model_dir: Path, tmp_path: Path
) -> None:
    """The engine accepts a registered model with no rows yet (it serves zero detections),
    so a detector that finds nothing on the first flights does not stop the programs."""
    from skyquery.pipeline.context import StoreDetections
    from skyquery.store import Catalog, ingest_flight_dir

    store = tmp_path / "s.duckdb"
    _register(store, model_dir)
    with Catalog.open(store) as cat:
        ingest_flight_dir(cat, flights[0])
        src = StoreDetections(cat)
        assert list(src.models()) == ["groundtruth", "car_model"]
        assert len(src.detections("car_model", ["f0"])) == 0
