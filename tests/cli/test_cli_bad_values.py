"""Every command with bad values: one ``error:`` line, exit 2, and nothing changed on disk.

Each row names a command line with placeholders for the sandbox's paths and a phrase the
error line must contain. The sandbox holds a user's file, a user's folder with a file in
it, an empty folder, a missing path, a real flight directory, a real store and a program;
the test snapshots every byte under it (and runs with it as the working folder, so default
outputs land there too) and asserts that a refused command changed none of it.
"""

from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path

import pytest

from media_helpers import write_test_video
from skyquery.cli.app import main

ROOT = Path(__file__).resolve().parents[2]
WORLD = ROOT / "examples" / "worlds" / "city_small.json"
ROUTE = ROOT / "examples" / "worlds" / "routes" / "survey_200m.json"
PARKING = ROOT / "examples" / "programs" / "parking.sky"

#: What an error line about a path that does not exist says.
MISSING = r"no such|not found|missing|found none|does not exist|found nothing"
#: What an error line about a folder given for a file (or a file for a folder) says.
FOLDER = r"folder|director"

#: (command line, a regex the one error line must match, case-insensitive).
CASES: list[tuple[str, str]] = [
    # ingest
    ("ingest {missing} --store {store}", MISSING),
    ("ingest {empty} --store {store}", "flight.json"),
    ("ingest {flight} --store {userdir}", "store"),
    # export
    ("export --table frames --out {userdir} --store {store}", FOLDER),
    ("export --table frames --out {empty} --store {store}", FOLDER),
    ("export --table nope --out {new}.csv --format csv --store {store}", "telemetry"),
    ("export --table telemetry --out {new}.geojson --store {missing}", MISSING),
    # check
    ("check {missing}", MISSING),
    ("check {empty}", FOLDER),
    ("check {tiny_cell}", "0.1"),
    # run
    ("run {program} --groundtruth {flight} --out {userfile}", "file"),
    ("run {missing} --groundtruth {flight} --out {new}", MISSING),
    ("run {program} --groundtruth {missing} --out {new}", MISSING),
    ("run {program} --store {missing} --out {new}", MISSING),
    ("run {program} --groundtruth {flight} --out {new} --cell 0", "cell"),
    ("run {program} --groundtruth {flight} --out {new} --cell -5", "cell"),
    ("run {program} --groundtruth {flight} --out {new} --miss-rate 2", "miss"),
    ("run {program} --detections {userfile} --out {new}", "parquet"),
    # telemetry
    ("telemetry {missing}", MISSING),
    ("telemetry {userfile}", "telemetry"),
    # route
    ("route --instance {empty}", FOLDER),
    ("route --instance {missing}", MISSING),
    ("route --problem {userfile}", "json"),
    ("route --instance {top} --time-limit -1", "time"),
    ("route --instance {top} --time-limit 1e12", "time"),
    # simulate
    ("simulate --world {empty} --route {route} --minutes 0.05 --out {new}", FOLDER),
    ("simulate --world {missing} --route {route} --minutes 0.05 --out {new}", MISSING),
    ("simulate --world {world} --route {route} --minutes 0.05 --seed -1 --out {new}", "seed"),
    ("simulate --world {world} --route {route} --minutes 0.05 --out {userfile}", "file"),
    ("simulate --world {world} --route {route} --minutes 0.05 --out {userdir}", FOLDER),
    ("simulate --world {world} --route {route} --minutes 0.05 --drones 0 --out {new}", "drones"),
    ("simulate --world {world} --route {route} --minutes 0.05 --drones -3 --out {new}", "drones"),
    ("simulate --world {world} --route {route} --minutes 0 --out {new}", "minutes"),
    ("simulate --world {world} --route {route} --minutes -1 --out {new}", "minutes"),
    ("simulate --world {world} --route {route} --minutes 0.05 --scale 0 --out {new}", "scale"),
    ("simulate --world {world} --route {route} --minutes 1e9 --out {new}", "minutes"),
    ("simulate --world {world} --route {route} --minutes 0.05 --fps 0 --out {new}", "fps"),
    # track
    ("track --mot {missing}", MISSING),
    ("track --mot {empty}", FOLDER),
    ("track --mot {mot} --max-age -1", "max"),
    ("track --mot {mot} --iou-threshold 2", "iou"),
    # align
    ("align {missing}", MISSING),
    ("align --photos {empty}", "photo"),
    ("align {flight} --scale 0 --out {new}", "scale"),
    ("align {flight} --sample-fps 0 --out {new}", "fps"),
    # process
    ("process {flight} --store {store} --align sift", "align"),
    ("process {flight} --store {store} --scale 0", "scale"),
    ("process {flight} --store {store} --align-sample-fps -2", "sample-fps"),
    ("process {flight} --store {store} --program {program}", "--out"),
    ("process {flight} --store {store} --out {new}", "--program"),
    ("process {flight} --store {store} --processes --ray auto", "both"),
    ("process {flight} --store {store} --workers -1", "workers"),
    ("process {flight} --store {userdir}", FOLDER),
    ("process {flight} --store {store} --program {missing} --out {new}", MISSING),
    # schedule-sim
    ("schedule-sim --weeks 0 --city synthetic --out {new}", "weeks"),
    ("schedule-sim --weeks 100 --city synthetic --out {new}", "weeks"),
    ("schedule-sim --weeks 0.1 --warmup-days 5 --city synthetic --out {new}", "warm"),
    ("schedule-sim --drones 0 --weeks 0.5 --city synthetic --out {new}", "drones"),
    ("schedule-sim --drones 1000 --weeks 0.5 --city synthetic --out {new}", "drones"),
    ("schedule-sim --weeks 0.5 --city synthetic --out {userfile}", "file"),
    ("schedule-sim --workers 0 --weeks 0.5 --city synthetic --out {new}", "workers"),
    # demo
    ("demo --out {userfile}", "file"),
    ("demo --out {userdir}", FOLDER),
    ("demo --out .", FOLDER),
    ("demo --out {new} --minutes 0", "minutes"),
    ("demo --out {new} --minutes 1e9", "minutes"),
    ("demo --out {new} --fps 0", "fps"),
    ("demo --out {new} --scale -1", "scale"),
    ("demo --out {new} --altitude 0", "altitude"),
]


@pytest.fixture(scope="module")
def store_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real store holding tests/data/flightdir_basic with a 2 s video."""
    d = tmp_path_factory.mktemp("store")
    flight = d / "flight"
    shutil.copytree(ROOT / "tests" / "data" / "flightdir_basic", flight)
    write_test_video(flight / "video.mp4")
    store = d / "project.duckdb"
    assert main(["ingest", str(flight), "--store", str(store)]) == 0
    return d


@pytest.fixture()
def sandbox(
    tmp_path: Path, store_template: Path, monkeypatch: pytest.MonkeyPatch
) -> dict[str, str]:
    """The paths the rows name, laid out under ``tmp_path`` (also the working folder)."""
    shutil.copytree(store_template / "flight", tmp_path / "flight")
    shutil.copy(store_template / "project.duckdb", tmp_path / "project.duckdb")
    (tmp_path / "notes.txt").write_text("a user's notes\n", encoding="utf-8")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.txt").write_text("a user's thesis\n", encoding="utf-8")
    (tmp_path / "empty").mkdir()
    (tmp_path / "tiny_cell.sky").write_text(
        "cars = ObjectDetection(Video, 'car_model')\n"
        "t = ObjectTracking(cars)\n"
        "m = ToMatrix(t, Count, 0.01)\n",
        encoding="utf-8",
    )
    shutil.copy(PARKING, tmp_path / "parking.sky")
    shutil.copy(ROOT / "tests" / "data" / "route_top_tiny.txt", tmp_path / "top.txt")
    shutil.copy(ROOT / "tests" / "data" / "mot_two_boxes_det.txt", tmp_path / "det.txt")
    monkeypatch.chdir(tmp_path)
    return {
        "missing": str(tmp_path / "no-such-thing"),
        "empty": str(tmp_path / "empty"),
        "userfile": str(tmp_path / "notes.txt"),
        "userdir": str(tmp_path / "mine"),
        "new": str(tmp_path / "new-output"),
        "flight": str(tmp_path / "flight"),
        "store": str(tmp_path / "project.duckdb"),
        "program": str(tmp_path / "parking.sky"),
        "tiny_cell": str(tmp_path / "tiny_cell.sky"),
        "top": str(tmp_path / "top.txt"),
        "mot": str(tmp_path / "det.txt"),
        "world": str(WORLD),
        "route": str(ROUTE),
    }


def _snapshot(root: Path) -> dict[str, str]:
    """Every path under ``root`` with a hash of its bytes ("dir" for folders)."""
    snap = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        snap[rel] = "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return snap


@pytest.mark.parametrize(("line", "phrase"), CASES, ids=[c[0] for c in CASES])
def test_bad_value_is_one_error_line_and_changes_nothing(
    line: str,
    phrase: str,
    sandbox: dict[str, str],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A bad value exits 2 with one `error:` line naming the fault; no file is added or changed."""
    before = _snapshot(tmp_path)
    capsys.readouterr()
    code = main(line.format(**sandbox).split())
    _out, err = capsys.readouterr()
    errors = [ln for ln in err.splitlines() if ln.startswith("error")]
    assert code == 2, (code, err[-2000:])
    # One error line; a located program error may show its source line and caret after it.
    assert len(errors) == 1, err[-2000:]
    assert re.search(phrase, errors[0], re.IGNORECASE), errors[0]
    assert "Traceback" not in err
    assert _snapshot(tmp_path) == before
