"""`skyquery run`'s inputs: the flights' region and layers, --model, paths, grid sizes."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import shapely

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _flight_dirs import make_flight_dir

from skyquery.engine.dataframes import Footprints
from skyquery.geo.crs import Region
from skyquery.store.export import GeoRows

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "programs"
PAPER = [EXAMPLES / f"{n}.sky" for n in ("parking", "pedestrians", "hazards")]
MODELS = ("--model", "car_model=groundtruth", "--model", "ped_model=groundtruth")
GT_PROGRAM = (
    "cars = ObjectDetection(Video, 'groundtruth')\n"
    "tracks = ObjectTracking(cars)\n"
    "raw = ToMatrix(tracks, Count, 10)\n"
)


def _program(tmp_path: Path, text: str = GT_PROGRAM, name: str = "p.sky") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _coords(geojson: dict) -> np.ndarray:  # type: ignore[type-arg]
    pts = [
        c
        for f in geojson["features"]
        for c in np.asarray(
            shapely.get_coordinates(shapely.from_geojson(json.dumps(f["geometry"])))
        )
    ]
    return np.asarray(pts)


def test_groundtruth_geojson_lies_in_the_flights_region(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Without --anchor, GeoJSON is placed by the region in flight.json (not at 0, 0)."""
    d = make_flight_dir(tmp_path, "f1", lon=8.68, lat=50.11)
    out = tmp_path / "out"
    code, _, err = cli("run", _program(tmp_path), "--groundtruth", d, "--out", out,
                       "--format", "geojson")  # fmt: skip
    assert code == 0, err
    region = Region("lot", 8.68, 50.11)
    # The flight sees 0..40 m of its region: lon/lat of that square (and a metre more).
    lon, lat = region.to_lonlat(np.array([-1.0, 41.0]), np.array([-1.0, 41.0]))
    for name in ("cars", "tracks", "raw"):
        xy = _coords(json.loads((out / f"{name}.geojson").read_text()))
        assert len(xy) > 0, name
        assert np.all((xy[:, 0] > lon[0]) & (xy[:, 0] < lon[1])), name
        assert np.all((xy[:, 1] > lat[0]) & (xy[:, 1] < lat[1])), name


def test_anchor_overrides_the_flights_region(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """--anchor, when given, places the output instead of flight.json's region."""
    d = make_flight_dir(tmp_path, "f1", lon=8.68, lat=50.11)
    out = tmp_path / "out"
    code, _, err = cli("run", _program(tmp_path), "--groundtruth", d, "--out", out,
                       "--format", "geojson", "--anchor", "-3.7,40.4")  # fmt: skip
    assert code == 0, err
    xy = _coords(json.loads((out / "cars.geojson").read_text()))
    assert np.allclose(xy[:, 0], -3.7, atol=1e-3) and np.allclose(xy[:, 1], 40.4, atol=1e-3)


def test_flights_of_two_regions_are_refused(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Two flights of different regions: one error line, nothing written."""
    a = make_flight_dir(tmp_path, "f1", region="lot")
    b = make_flight_dir(tmp_path, "f2", region="park", lon=-3.7, lat=40.4)
    out = tmp_path / "out"
    code, _, err = cli("run", _program(tmp_path), "--groundtruth", a, "--groundtruth", b,
                       "--out", out)  # fmt: skip
    assert code == 2 and not out.exists()
    assert err.strip() == (
        "error: expected flights of one region, got 'lot' (f1) and 'park' (f2); "
        "run each region on its own"
    )


def test_paper_programs_run_with_the_flights_layers(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """The paper's programs run as shipped: Import finds layers/ of the flight, --model maps
    car_model and ped_model to the ground truth; crosswalks is the layer's mask."""
    d = make_flight_dir(tmp_path, "f1")
    out = tmp_path / "out"
    code, stdout, err = cli("run", *PAPER, "--groundtruth", d, "--out", out, *MODELS)
    assert code == 0, err
    rows = dict(line.split("\t", 1) for line in stdout.splitlines())
    assert rows["cars"] == "Detections\t5" and rows["crosswalks"] == "Matrix\t64"
    cw = pq.read_table(out / "crosswalks.parquet").to_pylist()
    on = sorted((r["i"], r["j"]) for r in cw if r["value"] == 1.0)
    # The mask's third pixel row from the north (y 10..20 m), x 0..20 m, on 5 m cells.
    assert on == [(i, j) for i in (2, 3) for j in range(4)]
    lanes = pq.read_table(out / "cycling_lanes.parquet").to_pylist()
    assert sorted({r["j"] for r in lanes if r["value"] == 1.0}) == [6, 7]


def test_missing_import_lists_the_places_searched(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """An Import found nowhere: the error names the program's folder and each flight's layers."""
    d = make_flight_dir(tmp_path, "f1", layers=False)
    prog = _program(tmp_path, "lanes = Import('cycling-lanes.png')\n")
    code, _, err = cli("run", prog, "--groundtruth", d, "--out", tmp_path / "out")
    assert code == 2 and not (tmp_path / "out").exists()
    assert err.splitlines()[0] == (
        f"error: {prog}:1:16: expected an Import file 'cycling-lanes.png' in the program's "
        f"folder ({tmp_path}), the layers of flight {d} ({d / 'layers'}), found it in none"
    )


def test_unknown_model_names_file_line_col_and_the_fix(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A model the source lacks is a located error whose hint is the --model option."""
    d = make_flight_dir(tmp_path, "f1")
    code, _, err = cli("run", PAPER[0], "--groundtruth", d, "--out", tmp_path / "out")
    assert code == 2 and not (tmp_path / "out").exists()
    lines = err.splitlines()
    assert lines[0] == (
        f"error: {PAPER[0]}:1:31: expected a registered detection model, "
        "got unregistered model 'car_model'"
    )
    assert lines[-1] == (
        "hint: use --model car_model=groundtruth to run it on a simulated flight's ground truth"
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--bounds", "0,0,100000,100000"), "expected a grid of at most 10,000,000 cells, got "
         "100,000,000 for ToMatrix(tracks, Count, 10) (10 m cells over 100000 x 100000 m); "
         "use a larger cell"),
        (("--cell", "0.01"), "expected a default cell of at least 0.1 m (a finite number), "
         "got 0.01"),
        (("--seed", "-1"), "expected a seed in [0, 2**63), got -1"),
        (("--miss-rate", "2"), "miss_rate must be in [0, 1), got 2.0"),
        (("--model", "car_model"), "expected --model NAME=MODEL (e.g. car_model=groundtruth), "
         "got 'car_model'"),
        (("--format", "shapefile"), "expected --format as a comma-separated list of parquet, "
         "geojson, csv, got 'shapefile'"),
        (("--bounds", "0,0,-5,10"), "expected --bounds xmin,ymin,xmax,ymax with xmax > xmin and "
         "ymax > ymin, got (0.0, 0.0, -5.0, 10.0)"),
    ],
)  # fmt: skip
def test_bad_numbers_are_one_line_and_write_nothing(cli, tmp_path: Path, args, message) -> None:  # type: ignore[no-untyped-def]
    """Huge grids, tiny cells, negative seeds and malformed options: one error line, exit 2,
    no output folder."""
    d = make_flight_dir(tmp_path, "f1")
    out = tmp_path / "out"
    code, _, err = cli("run", _program(tmp_path), "--groundtruth", d, "--out", out, *args)
    assert (code, err.strip()) == (2, f"error: {message}")
    assert not out.exists()


def test_grid_limit_holds_for_a_program_cell(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """ToMatrix(t, Count, 0.1) over a 2 km extent is refused before anything is allocated."""
    d = make_flight_dir(tmp_path, "f1")
    prog = _program(tmp_path, GT_PROGRAM.replace("Count, 10", "Count, 0.1"))
    code, _, err = cli("run", prog, "--groundtruth", d, "--out", tmp_path / "o",
                       "--bounds", "0,0,2000,2000")  # fmt: skip
    assert code == 2 and err.startswith(
        "error: expected a grid of at most 10,000,000 cells, got 400,000,000 for "
        "ToMatrix(tracks, Count, 0.1) (0.1 m cells over 2000 x 2000 m)"
    )


def test_out_must_be_a_folder_we_may_write(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """--out naming a file, a path under a file, or a folder with a foreign file of an
    output's name: one error line, and nothing changes on disk."""
    d = make_flight_dir(tmp_path, "f1")
    prog = _program(tmp_path)
    file = tmp_path / "notes.txt"
    file.write_text("mine")
    code, _, err = cli("run", prog, "--groundtruth", d, "--out", file)
    assert (code, err.strip()) == (
        2, f"error: expected --out to name a folder, got the existing file {file}")  # fmt: skip
    code, _, err = cli("run", prog, "--groundtruth", d, "--out", file / "sub")
    sub = file / "sub"
    assert (code, err.strip()) == (
        2, f"error: expected --out under a folder, got {sub} under the file {file}")  # fmt: skip
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "cars.parquet").write_text("not SkyQuery's")
    code, _, err = cli("run", prog, "--groundtruth", d, "--out", mine)
    assert code == 2 and "cars.parquet that an earlier run did not write" in err
    assert file.read_text() == "mine" and [p.name for p in mine.iterdir()] == ["cars.parquet"]
    assert (mine / "cars.parquet").read_text() == "not SkyQuery's"


def test_rerun_replaces_its_own_files_only(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A second run into the same folder replaces what the first wrote (its manifest),
    removes the formats it no longer writes and keeps the user's other files."""
    d = make_flight_dir(tmp_path, "f1")
    prog = _program(tmp_path)
    out = tmp_path / "out"
    assert cli("run", prog, "--groundtruth", d, "--out", out, "--format", "csv")[0] == 0
    (out / "README.txt").write_text("my notes")
    code, _, err = cli("run", prog, "--groundtruth", d, "--out", out)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == [
        ".skyquery-run.json", "README.txt", "cars.parquet", "raw.parquet",
        "tracks.detections.parquet", "tracks.parquet",
    ]  # fmt: skip


@pytest.mark.parametrize(
    ("option", "kind", "message"),
    [
        ("--groundtruth", "file", "expected --groundtruth to name a folder, got the file {p}"),
        ("--groundtruth", "missing", "expected --groundtruth to name an existing folder, got {p} "
         "(no such folder)"),
        ("--detections", "folder", "expected --detections to name a file, got the folder {p}"),
        ("--detections", "missing", "expected --detections to name an existing file, got {p} "
         "(no such file)"),
    ],
)  # fmt: skip
def test_input_paths_are_checked(cli, tmp_path: Path, option, kind, message) -> None:  # type: ignore[no-untyped-def]
    """A file for a folder, a folder for a file, a missing path: one line, nothing written."""
    p = tmp_path / "input"
    if kind == "file":
        p.write_text("x")
    elif kind == "folder":
        p.mkdir()
    foot = tmp_path / "foot.parquet"
    pq.write_table(Footprints.empty().to_arrow(), foot)
    extra = ("--footprints", foot) if option == "--detections" else ()
    out = tmp_path / "out"
    code, _, err = cli("run", _program(tmp_path), option, p, *extra, "--out", out)
    assert (code, err.strip()) == (2, "error: " + message.format(p=p))
    assert not out.exists()


def _frames_geoparquet(path: Path, region: Region) -> None:
    """What `skyquery export --table frames --format geoparquet` writes: lon/lat polygons."""
    square = shapely.box(0.0, 0.0, 40.0, 40.0)

    def to_lonlat(xy: np.ndarray) -> np.ndarray:
        lon, lat = region.to_lonlat(xy[:, 0], xy[:, 1])
        return np.column_stack([lon, lat])

    poly = shapely.transform(square, to_lonlat)
    props = pa.table({"flight_id": ["f1"] * 5, "frame_idx": list(range(5)),
                      "t": [1700000000.0 + k for k in range(5)], "x_m": [20.0] * 5})  # fmt: skip
    GeoRows(props, np.asarray([poly] * 5, dtype=object)).to_geoparquet(path)


def test_footprints_may_be_an_exported_frames_geoparquet(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """An exported frames GeoParquet (lon/lat) with --anchor gives the same matrix as the
    engine's footprint_wkb table; without --anchor it is one error line."""
    from skyquery.engine.ops.detection import GroundTruthSource

    region = Region("lot", 8.68, 50.11)
    d = make_flight_dir(tmp_path, "f1")
    gt = GroundTruthSource.from_flight_dirs([d])
    det, foot, geo = tmp_path / "det.parquet", tmp_path / "foot.parquet", tmp_path / "geo.parquet"
    pq.write_table(gt.detections("groundtruth", ["f1"]).to_arrow(), det)
    pq.write_table(gt.footprints.to_arrow(), foot)
    _frames_geoparquet(geo, region)
    prog = _program(tmp_path)
    code, _, err = cli(
        "run", prog, "--detections", det, "--footprints", foot, "--out", tmp_path / "a"
    )
    assert code == 0, err
    code, _, err = cli("run", prog, "--detections", det, "--footprints", geo, "--out",
                       tmp_path / "b", "--anchor", "8.68,50.11")  # fmt: skip
    assert code == 0, err
    a = pq.read_table(tmp_path / "a" / "raw.parquet").to_pylist()
    b = pq.read_table(tmp_path / "b" / "raw.parquet").to_pylist()
    assert len(a) == 16 and [r["value"] for r in a] == [r["value"] for r in b]
    code, _, err = cli(
        "run", prog, "--detections", det, "--footprints", geo, "--out", tmp_path / "c"
    )
    assert code == 2 and not (tmp_path / "c").exists()
    assert err.strip() == (
        "error: expected --anchor LON,LAT (the region the detections' metres are in) to read "
        f"the lon/lat footprints of {geo}, got none"
    )


def test_run_warns_of_a_redefined_name(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A name defined twice runs (later uses see the new one) with a located warning."""
    d = make_flight_dir(tmp_path, "f1")
    prog = _program(tmp_path, GT_PROGRAM + "tracks = Select(tracks, length > 3)\n")
    code, stdout, err = cli("run", prog, "--groundtruth", d, "--out", tmp_path / "o")
    assert code == 0
    assert err.splitlines()[0] == (
        f"warning: {prog}:4:1: 'tracks' is defined again (first at {prog}:2:1); "
        "later uses see this one"
    )
    assert "tracks\tSequences\t1" in stdout.splitlines()
