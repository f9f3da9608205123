"""The closed loop: priorities → routes → fleet over MAVLink → process, round after round.

Known answers: the store's engine state holds exactly the flights that landed; round 2's
routes collect round 1's highest priorities (read back from ``priorities.parquet``); a
drone's first fix of a round is where it landed the round before; a loop killed mid-run
and resumed has the tables the engine gives over the same flights in one go; a drone
whose link is cut comes home by its failsafe and the loop goes on.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from skyquery.engine.dataframes.matrix import Matrix
from skyquery.errors import ParamError
from skyquery.fleet.mission import DroneMission, MissionParams
from skyquery.fleet.physics import VehicleParams
from skyquery.pipeline.loop import (
    OUTPUTS_DIR,
    ClosedLoop,
    LoopParams,
    cell_prizes,
    read_priorities,
    run_loop,
)
from skyquery.pipeline.loop_fleet import LoopFleet
from skyquery.pipeline.loop_state import STATE_JSON, LoopStateError

#: Short routes, a fast charger and a gentle speed-up for a shared 2-core machine.
FAST = {
    "speedup": 12.0,
    "max_route_s": 45.0,
    "vehicle": VehicleParams(disarm_delay_s=0.0, charge_power_w=5000.0),
    "mission": MissionParams(charge_check_s=30.0),
    "telemetry_hz": 2.0,
}


def _params(**kw: Any) -> LoopParams:
    return LoopParams(**{"drones": 2, "rounds": 2, **FAST, **kw})


def _state(out: Path) -> dict[str, Any]:
    return json.loads((out / STATE_JSON).read_text())


@pytest.fixture(scope="module")
def loop2(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict[str, Any]], Any]:
    """Two drones, two rounds, video off (noisy ground truth); the folder and events."""
    import torch

    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("loop")
    events: list[dict[str, Any]] = []
    prio_after_1: list[Matrix | None] = []

    def on_event(ev: dict[str, Any]) -> None:
        events.append(ev)
        if ev["type"] == "loop" and ev["event"] == "round_end" and ev["round"] == 1:
            prio_after_1.append(read_priorities(out / OUTPUTS_DIR))

    summary = run_loop(out / "s.duckdb", out, _params(), on_event=on_event)
    return out, events, (summary, prio_after_1[0])


def _engine_flights(store: Path) -> list[str]:
    """The flights the program's state in the store says it has processed."""
    from skyquery.engine.execute import STATE_PREFIX
    from skyquery.store import Catalog
    from skyquery.store.state import StoreState

    with Catalog.open(store) as cat:
        raw = StoreState(cat).get(STATE_PREFIX + "meta")
    assert raw is not None
    return list(json.loads(raw)["flights"])


def _flight_ids(out: Path) -> list[str]:
    return sorted(json.loads((d / "flight.json").read_text())["id"]
                  for d in (out / "flights").glob("*/*"))  # fmt: skip


def test_every_landed_flight_is_processed_once(loop2: Any) -> None:
    out, _, (summary, _) = loop2
    st = _state(out)
    assert st["rounds_done"] == 2 and summary.rounds == 2
    ids = _flight_ids(out)
    assert len(ids) == 4  # two drones, two rounds, every mission landed
    assert sorted(st["processed"]) == sorted(st["flights"])
    assert sorted(_engine_flights(out / "s.duckdb")) == ids
    assert summary.flights == 4 and summary.failed_missions == []


def test_round_two_visits_round_one_priorities(loop2: Any) -> None:
    """Round 2's routes hold the top cell of round 1's priorities, and the priority of the
    observed cells they visit is above the observed cells' mean."""
    out, _, (_, prio1) = loop2
    assert prio1 is not None and len(prio1)
    _grid, ids, prizes = cell_prizes(prio1, prio1.grid)
    n_seen = len(np.unique(prio1.cell_id))
    seen = dict(zip(ids[:n_seen].tolist(), prizes[:n_seen].tolist(), strict=True))
    visited = [c for r in _state(out)["rounds"][1:2] for cells in r["cells"].values()
               for c in cells]  # fmt: skip
    top = max(seen, key=lambda c: seen[c])
    assert top in visited
    vis_seen = [seen[c] for c in visited if c in seen]
    assert np.mean(vis_seen) >= np.mean(list(seen.values()))
    # The route files say the same as the loop's state.
    for name in ("d1", "d2"):
        f = out / "routes" / "round-0002" / f"{name}.json"
        if f.is_file():
            cells = [w["cell"] for w in json.loads(f.read_text())["waypoints"]]
            assert cells == _state(out)["rounds"][1]["cells"][name]


def test_no_drone_is_teleported(loop2: Any) -> None:
    """Each drone starts round 2 where it landed in round 1 (its last fix on the pad),
    and its round-2 survey's first fix is above that spot (it took off straight up)."""
    from skyquery.flight.io import read_flight_dir
    from skyquery.sim.world import World, WorldParams

    out, events, _ = loop2
    region = World(WorldParams(seed=0)).region
    rnd, last, first = 0, {}, {}
    for e in events:
        if e["type"] == "loop" and e["event"] == "round_start":
            rnd = e["round"]
        elif e["type"] == "drone" and e["drone"]["lon"] is not None:
            d = e["drone"]
            xy = region.to_local([d["lon"]], [d["lat"]])
            pos = (float(xy[0][0]), float(xy[1][0]))
            if rnd == 1:
                last[d["id"]] = pos
            elif rnd == 2 and d["id"] not in first:
                first[d["id"]] = pos
    assert set(last) == set(first) == {"d1", "d2"}
    for drone in ("d1", "d2"):
        assert math.dist(last[drone], first[drone]) < 3.0
        dirs = sorted((out / "flights" / drone).iterdir(), key=lambda d: d.name)
        b = read_flight_dir(dirs[1], require_media=False)
        xb, yb = region.to_local([b.telemetry.lon[0]], [b.telemetry.lat[0]])
        assert math.dist(last[drone], (float(xb[0]), float(yb[0]))) < 6.0
    assert math.dist(last["d1"], last["d2"]) > 7.0  # each on its own pad, 10 m apart


def test_video_off_frames_are_the_sampled_poses_and_cars_are_tracked(loop2: Any) -> None:
    """Without video a flight's frames are its true poses at 2 Hz, numbered 0, 1, ...; on
    them SORT follows each car while it is in view (a sequence holds one true object, and
    lasts as long as the car stays in the picture)."""
    from skyquery.flight.groundtruth import groundtruth_dir, read_footprints, read_poses

    out, _, _ = loop2
    for d in out.glob("flights/*/*"):
        poses = read_poses(groundtruth_dir(d))
        assert poses.frame_idx.tolist() == list(range(len(poses)))
        assert np.allclose(np.diff(poses.t), 0.5, atol=0.051)
        assert read_footprints(groundtruth_dir(d)).frame_idx.tolist() == list(range(len(poses)))
    cars = pq.read_table(out / OUTPUTS_DIR / "cars.parquet").to_pandas()
    key = dict(zip(cars["id"], zip(cars["flight_id"], cars["object_id"], strict=True),
                   strict=True))  # fmt: skip
    seqs = pq.read_table(out / OUTPUTS_DIR / "car_traj.parquet").to_pandas()
    pure = [len({key[i] for i in ids}) == 1 for ids in seqs["detection_ids"]]
    assert len(seqs) and np.mean(pure) >= 0.9  # a sequence follows one car (rare swaps)
    # A car under a drone at 8 m/s stays in view for about 6 s (12 frames): its track
    # lasts. With the truth log's frame numbers kept every 5th frame, none outlived 1.
    assert max(len(ids) for ids in seqs["detection_ids"]) >= 8
    seen = cars.groupby(["flight_id", "object_id"]).size()
    assert len(seqs) <= 2 * int((seen >= 3).sum())  # about one sequence per car in view


def test_a_flight_without_frames_is_not_processed(loop2: Any, tmp_path: Path) -> None:
    """A landed flight with true poses has frames; one whose mission returned before its
    survey (a flight.json, no ``groundtruth/poses.csv``) has none and is skipped."""
    from skyquery.pipeline.loop import has_frames

    out, _, _ = loop2
    assert all(has_frames(d) for d in out.glob("flights/*/*"))
    empty = tmp_path / "d3-1"
    empty.mkdir()
    (empty / "flight.json").write_text('{"id": "d3-1"}')
    assert not has_frames(empty)


def test_the_vehicles_stream_position_at_the_loops_telemetry_rate(loop2: Any) -> None:
    """``telemetry_hz=2``: each flight's recorded telemetry (GLOBAL_POSITION_INT) is 2 Hz
    of simulated time, not the vehicles' default 10 Hz."""
    from skyquery.flight.io import read_flight_dir

    out, _, _ = loop2
    for d in out.glob("flights/*/*"):
        t = read_flight_dir(d, require_media=False).telemetry.t
        assert len(t) > 20
        assert float(np.median(np.diff(t))) == pytest.approx(0.5, abs=0.01)
    with pytest.raises(ParamError, match=r"expected --telemetry-hz in \[0\.2, 50\], got 0\.0"):
        LoopParams(rounds=1, telemetry_hz=0.0)


def test_a_store_without_the_flights_processed_before_is_refused(
    loop2: Any, tmp_path: Path
) -> None:
    """Flights the loop processed before, but a store whose engine state never saw them:
    one line saying so, nothing run."""
    from skyquery.engine.project import load_project
    from skyquery.pipeline.loop import DEFAULT_PROGRAM
    from skyquery.pipeline.loop_engine import run_flight_dirs

    out, _, _ = loop2
    lp = ClosedLoop(tmp_path / "other.duckdb", out, _params())
    seen = sorted(out.glob("flights/*/*"))
    with pytest.raises(ParamError, match=r"expected the engine state in .* to hold flight d"):
        run_flight_dirs(load_project([DEFAULT_PROGRAM]), tmp_path / "other.duckdb",
                        tmp_path / "o", [], lp.world.region, lp.run_params, lp.p.groundtruth,
                        seen=seen)  # fmt: skip


def test_each_round_is_scored_against_the_true_parked_cars(loop2: Any) -> None:
    """Every round's summary holds the error of ``raw`` and ``counts`` against the truth,
    as :func:`counts_errors` computes it from the last outputs at the last round's end."""
    from skyquery.geo.grid import Grid
    from skyquery.pipeline.loop_score import counts_errors

    out, _, _ = loop2
    st = _state(out)
    for r in st["rounds"]:
        assert set(r["error"]) == {"truth", "raw", "counts"}
        assert 0.0 <= r["error"]["raw"] <= 2 * r["error"]["truth"] + 1
    lp = ClosedLoop(out / "s.duckdb", out, _params())
    grid = Grid.covering(lp.world.bounds_m, 64.0)
    last = st["rounds"][-1]
    assert (
        counts_errors(out / OUTPUTS_DIR, lp.city, grid, last["t1_s"], ("raw", "counts"))
        == (last["error"])
    )


def test_events_are_the_servers_shapes(loop2: Any) -> None:
    _, events, _ = loop2
    drones = [e["drone"] for e in events if e["type"] == "drone"]
    assert {d["id"] for d in drones} == {"d1", "d2"}
    assert {"takeoff", "survey", "idle"} <= {d["state"] for d in drones}
    assert all(0.0 <= d["battery_frac"] <= 1.0 for d in drones if d["battery_frac"] is not None)
    rows = [e for e in events if e["type"] == "rows" and e["dataframe"] == "cars"]
    assert len(rows) == 2 and rows[1]["rows"] > rows[0]["rows"] > 0
    ends = [e["round"] for e in events if e["type"] == "loop" and e["event"] == "round_end"]
    assert ends == [1, 2]


def _from_scratch(out: Path, tmp: Path) -> dict[str, Any]:
    """The program over every flight of ``out`` in one fresh run (a new store)."""
    from skyquery.engine.project import load_project
    from skyquery.pipeline.loop import DEFAULT_PROGRAM
    from skyquery.pipeline.loop_engine import run_flight_dirs

    lp = ClosedLoop(tmp / "fresh.duckdb", out, _params())
    dirs = sorted(out.glob("flights/*/*"), key=lambda d: d.name.rsplit("-", 1)[-1])
    frames, _ = run_flight_dirs(load_project([DEFAULT_PROGRAM]), tmp / "fresh.duckdb",
                                tmp / "fresh-out", dirs, lp.world.region, lp.run_params,
                                lp.p.groundtruth)  # fmt: skip
    return frames


def _table(path: Path) -> dict[str, list[Any]]:
    t = pq.read_table(path).to_pydict()
    return {k: [None if isinstance(v, float) and math.isnan(v) else v for v in col]
            for k, col in t.items()}  # fmt: skip


def test_killed_loop_resumes_with_the_tables_of_one_run(tmp_path: Path) -> None:
    """SIGKILL once round 1's flights have landed (before or after their processing);
    the resumed loop's outputs equal one fresh run of the program over the same flights."""
    out = tmp_path / "loop"
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from test_loop import _params\n"
        "from skyquery.pipeline.loop import run_loop\n"
        "from pathlib import Path\n"
        f"out = Path({str(out)!r})\n"
        "run_loop(out / 's.duckdb', out, _params())\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if (out / STATE_JSON).is_file() and _state(out)["flights"]:
                break
            time.sleep(0.05)
        else:
            raise AssertionError("round 1 never landed")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert _state(out)["rounds_done"] <= 1
    run_loop(out / "s.duckdb", out, _params())
    st = _state(out)
    assert st["rounds_done"] == 2
    assert sorted(_engine_flights(out / "s.duckdb")) == _flight_ids(out)
    fresh = _from_scratch(out, tmp_path)
    for name in ("cars", "raw", "priorities"):
        assert len(fresh[name]) > 0
        assert _table(out / OUTPUTS_DIR / f"{name}.parquet") == _table(
            tmp_path / "fresh-out" / f"{name}.parquet"
        ), name


def test_cut_link_ends_the_sortie_by_failsafe_and_the_loop_goes_on(tmp_path: Path) -> None:
    """d1's radio goes silent after its first waypoint: its vehicle flies home (RTL) by
    itself, the mission lands and uploads; d2 flies its route; round 2 flies both."""
    cut_done = threading.Event()

    def on_mission(name: str, m: DroneMission, fleet: LoopFleet) -> None:
        if name != "d1" or cut_done.is_set():
            return
        i = fleet.names.index(name)

        def cut() -> None:
            v = fleet.vehicles[i]
            while v.mission_current < 4:
                time.sleep(0.005)
            fleet.radios[i].cut = True
            fleet.clock.sleep(60.0)
            fleet.radios[i].cut = False
            cut_done.set()

        threading.Thread(target=cut, daemon=True).start()

    out = tmp_path / "loop"
    events: list[dict[str, Any]] = []
    lp = ClosedLoop(out / "s.duckdb", out, _params(), on_event=events.append,
                    on_mission=on_mission)  # fmt: skip
    summary = lp.run()
    assert cut_done.is_set()
    d1 = [e["drone"] for e in events if e["type"] == "drone" and e["drone"]["id"] == "d1"]
    lost = [d for d in d1 if "link lost" in (d["message"] or "")]
    assert lost and lost[0]["state"] == "survey"
    ret = next(d for d in d1 if d["state"] == "return")
    assert ret["message"].startswith("link lost")
    st = _state(out)
    assert st["rounds_done"] == 2
    r1 = st["rounds"][0]
    assert r1["flights"] == 2 and r1["failed"] == []  # d1 came home and uploaded
    assert len(_flight_ids(out)) == 4 and summary.flights == 4


def test_bad_settings_are_one_line(tmp_path: Path) -> None:
    with pytest.raises(ParamError, match="--rounds N or --sim-hours H"):
        LoopParams()
    with pytest.raises(ParamError, match="--model car_model=groundtruth with --no-video"):
        LoopParams(rounds=1, models={"car_model": "cars-v1"})
    with pytest.raises(ParamError, match=r"--drones in 1\.\.16, got 0"):
        LoopParams(rounds=1, drones=0)
    with pytest.raises(ParamError, match=r"--dwell-s in \[0, 600\) \(shorter than a route\)"):
        LoopParams(rounds=1, dwell_s=900.0)
    out = tmp_path / "o"
    out.mkdir()
    (out / STATE_JSON).write_text("{not json")
    with pytest.raises(LoopStateError, match="unreadable"):
        run_loop(out / "s.duckdb", out, _params())
    (out / STATE_JSON).write_text(json.dumps({"format": "skyquery-loop/1", "settings":
                                              {"drones": 3}}))  # fmt: skip
    with pytest.raises(LoopStateError, match="resume with drones=3"):
        run_loop(out / "s.duckdb", out, _params())


def test_survey_then_priorities() -> None:
    """No priorities: every cell at prize 1; with them, the latest row per cell, unseen
    cells at the median."""
    from skyquery.geo.grid import Grid

    g = Grid((0.0, 0.0), 10.0, (2, 2))
    grid, ids, prizes = cell_prizes(None, g)
    assert grid is g
    assert ids.tolist() == [0, 1, 2, 3] and prizes.tolist() == [1, 1, 1, 1]
    m = Matrix(g, np.array([0, 0, 0]), np.array([0, 0, 1]), np.array([1.0, 2.0, 1.0]),
               np.array([5.0, 3.0, 1.0]))  # fmt: skip
    _grid, ids, prizes = cell_prizes(m, g)
    got = dict(zip(ids.tolist(), prizes.tolist(), strict=True))
    assert got == {0: 3.0, 1: 1.0, 2: 2.0, 3: 2.0}  # cell 0's latest is 3; median 2


def test_cli_refuses_a_folder_that_is_not_a_loops(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``skyquery loop --out`` on a folder of other files: one error line, exit 2."""
    from skyquery.cli.app import main

    (tmp_path / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert main(["loop", "--out", str(tmp_path), "--rounds", "1"]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [
        f"error: expected --out to be new, empty or a loop's folder (with loop.json), got "
        f"{tmp_path}, which holds other files"
    ]
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert main(["loop", "--out", str(tmp_path / "new")]) == 2
    assert "expected --rounds N or --sim-hours H" in capsys.readouterr().err
