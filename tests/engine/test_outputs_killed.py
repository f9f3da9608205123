"""A run killed outright while writing its outputs: the next run finds the old files or the
new ones, never a mix, and no staging or backup folder is left.

Each case writes run 1 into a folder, then kills run 2 (a child process, ``os._exit``, so no
clean-up runs) at its k-th ``os.replace`` inside :func:`write_outputs`, for every k, and then
once more at its clean-up, after its manifest is in place; then it lets
:func:`check_out_dir` (which every run calls first) put the folder right.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from skyquery.engine.dataframes import Matrix
from skyquery.engine.outputs import MANIFEST, check_out_dir, write_outputs
from skyquery.geo.crs import Region
from skyquery.geo.grid import Grid

REGION = Region("lot", 8.68, 50.11)
GRID = Grid((0.0, 0.0), 1.0, (2, 2))

#: Run 2 in a child: the same names as run 1 with new values and one more dataframe, killed
#: at the k-th os.replace of write_outputs (k = 0: not killed; k = -1: at the clean-up).
CHILD = """
import os, sys
from pathlib import Path
import skyquery.engine.outputs as outputs
from skyquery.engine.dataframes import Matrix
from skyquery.geo.crs import Region
from skyquery.geo.grid import Grid

k, out = int(sys.argv[1]), Path(sys.argv[2])
calls = [0]
real = os.replace


def replace(a, b):
    calls[0] += 1
    if calls[0] == k:
        os._exit(9)
    real(a, b)


def rmtree(*args, **kwargs):
    if k == -1:  # after every file is in place, before the clean-up
        os._exit(9)
    real_rmtree(*args, **kwargs)


real_rmtree = outputs.shutil.rmtree
outputs.os.replace = replace
outputs.shutil.rmtree = rmtree
g = Grid((0.0, 0.0), 1.0, (2, 2))
frames = {
    name: Matrix(g, [0, 1], [1, 1], [2.0, 2.0], [v, v])
    for name, v in (("a", 20.0), ("b", 21.0), ("c", 22.0))
}
outputs.write_outputs(frames, out, Region("lot", 8.68, 50.11), ("parquet", "csv"))
print(calls[0])
"""


def _values(out: Path) -> dict[str, float]:
    """The first value of each Parquet file the manifest lists, by dataframe name."""
    files = json.loads((out / MANIFEST).read_text())["files"]
    return {
        f.removesuffix(".parquet"): pq.read_table(out / f).column("value")[0].as_py()
        for f in files
        if f.endswith(".parquet")
    }


def _run_child(k: int, out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", CHILD, str(k), str(out)], capture_output=True, text=True
    )


@pytest.fixture(scope="module")
def n_replaces(tmp_path_factory: pytest.TempPathFactory) -> int:
    """How many os.replace calls run 2 makes when nothing kills it."""
    out = tmp_path_factory.mktemp("count") / "out"
    frames = {n: Matrix(GRID, [0], [0], [1.0], [1.0]) for n in ("a", "b")}
    write_outputs(frames, out, REGION, ("parquet", "csv"))
    done = _run_child(0, out)
    assert done.returncode == 0, done.stderr
    return int(done.stdout)


def test_every_kill_point_leaves_the_old_files_or_the_new(n_replaces: int, tmp_path: Path) -> None:
    """Old: a=10, b=11 (and a user's file); new: a=20, b=21, c=22; nothing in between."""
    # Run 1 moves nothing out (a new folder): 4 files and the manifest in; run 2 moves
    # those 5 out and 6 files and the manifest in.
    assert n_replaces == 5 + 7
    outcomes = set()
    for k in [*range(1, n_replaces + 1), -1]:
        out = tmp_path / f"k{k + 1}"
        frames = {
            n: Matrix(GRID, [0, 1], [1, 1], [1.0, 1.0], [v, v])
            for n, v in (("a", 10.0), ("b", 11.0))
        }
        write_outputs(frames, out, REGION, ("parquet", "csv"))
        (out / "notes.txt").write_text("a user's file\n")
        killed = _run_child(k, out)
        assert killed.returncode == 9, killed.stderr
        check_out_dir(out, ["a.parquet", "c.parquet"])
        got = _values(out)
        assert got in ({"a": 10.0, "b": 11.0}, {"a": 20.0, "b": 21.0, "c": 22.0}), (k, got)
        outcomes.add(len(got))
        listed = set(json.loads((out / MANIFEST).read_text())["files"])
        assert {p.name for p in out.iterdir()} == listed | {MANIFEST, "notes.txt"}, k
        assert (out / "notes.txt").read_text() == "a user's file\n"
    # Killed before run 2's manifest is in place: the old files; at the clean-up: the new.
    assert outcomes == {2, 3}
