"""``skyquery route``: JSON for instances and problem files, and its user errors."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest


def test_route_instance_prints_score_and_node_paths(cli, test_data: Path) -> None:  # type: ignore[no-untyped-def]
    """The tiny TOP file: score 30, paths start at row 0 and end at row 4, lengths <= tmax."""
    code, out, err = cli(
        "route",
        "--instance",
        test_data / "route_top_tiny.txt",
        "--solver",
        "ortools",
        "--time-limit",
        "0.1",
    )
    assert code == 0, err
    doc = json.loads(out)
    assert doc["score"] == 30 and doc["format"] == "top"
    assert sorted(doc["routes"]) == [[0, 1, 4], [0, 2, 4]]
    assert all(length <= 10.5 for length in doc["lengths"])
    assert doc["solve_time_s"] > 0 and doc["reason"] is None


def test_route_problem_json_hand_computed(cli, test_data: Path) -> None:  # type: ignore[no-untyped-def]
    """The two-drone problem: 'pad' takes cell 101 (4), 'air' takes 102 (3); 103 is claimed."""
    code, out, err = cli(
        "route",
        "--problem",
        test_data / "route_problem_two_drones.json",
        "--solver",
        "pyvrp",
        "--time-limit",
        "0.1",
    )
    assert code == 0, err
    doc = json.loads(out)
    assert doc["drones"] == ["pad", "air"]
    assert doc["routes"] == [[101], [102]]
    assert doc["score"] == 7.0
    assert doc["durations_s"] == pytest.approx([22.0, 5.0 + math.hypot(20.0, 5.0)])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((), "expected exactly one of --instance FILE or --problem FILE, got neither"),
        (("--instance", "nope.txt"), "expected an instance file, found nothing at nope.txt"),
        (("--instance", "."), "expected an instance file, got the folder ."),
        (("--problem", "."), "expected a problem JSON file, got the folder ."),
        (("--problem", "nope.json"), "expected a problem JSON file, found nothing at nope.json"),
        (("--instance", "route_top_tiny.txt", "--solver", "cplex"), "solver must be one of"),
        (("--instance", "route_top_tiny.txt", "--time-limit", "-1"), "time_limit_s must be in (0,"),
        (("--instance", "route_top_tiny.txt", "--time-limit", "1e12"), "86400] seconds, got 1e+12"),
        (("--instance", "route_top_row_count_mismatch.txt"), "expected n = 4 node rows, got 3"),
        (("--problem", "route_top_tiny.txt"), "expected JSON in"),
    ],
)
def test_route_user_errors_exit_2(
    cli, test_data: Path, args: tuple[str, ...], message: str
) -> None:  # type: ignore[no-untyped-def]
    """Bad flags and bad files print one 'error: ...' line and exit 2."""
    fixed = [str(test_data / a) if a.startswith("route_") else a for a in args]
    code, out, err = cli("route", *fixed)
    assert code == 2 and out == ""
    assert err.startswith("error: ") and message in err


def test_route_help_has_example(cli) -> None:  # type: ignore[no-untyped-def]
    """``route --help`` shows an Example block."""
    code, out, _ = cli("route", "--help")
    assert code == 0 and "Example:" in out and "--instance" in out


EXAMPLE = Path(__file__).resolve().parents[2] / "examples/problems/parking_three_drones.json"


@pytest.mark.parametrize("solver", ["ortools", "pyvrp"])
def test_route_example_problem_respects_the_battery(cli, solver: str) -> None:  # type: ignore[no-untyped-def]
    """The shipped example: optimum 66 (proven by solve_exact), every route within its battery."""
    code, out, err = cli("route", "--problem", EXAMPLE, "--solver", solver, "--time-limit", "0.5")
    assert code == 0, err
    doc = json.loads(out)
    spec = json.loads(EXAMPLE.read_text())
    cells = {c["id"]: c for c in spec["cells"]}
    drones = {d["name"]: d for d in spec["drones"]}
    visited = [i for r in doc["routes"] for i in r]
    assert len(visited) == len(set(visited))  # no cell twice
    assert not set(visited) & set(spec["claimed"])
    assert doc["score"] == pytest.approx(sum(cells[i]["prize"] for i in visited))
    assert doc["score"] == pytest.approx(66.0)
    for name, route in zip(doc["drones"], doc["routes"], strict=True):
        d = drones[name]
        stops = [
            (d["x_m"], d["y_m"]),
            *((cells[i]["x_m"], cells[i]["y_m"]) for i in route),
            (spec["depot"]["x_m"], spec["depot"]["y_m"]),
        ]
        legs_m = sum(math.dist(stops[k], stops[k + 1]) for k in range(len(stops) - 1))
        duration_s = legs_m / d["speed_mps"] + sum(cells[i]["dwell_s"] for i in route)
        assert duration_s <= d["battery_s"] * (1 + 1e-9)


def test_route_help_example_file_exists(cli) -> None:  # type: ignore[no-untyped-def]
    """The ``--problem`` file that ``route --help`` names is shipped in examples/problems."""
    code, out, _ = cli("route", "--help")
    assert code == 0 and "examples/problems/parking_three_drones.json" in out
    assert EXAMPLE.is_file()


def test_route_help_lists_exactly_the_back_end_table(cli) -> None:  # type: ignore[no-untyped-def]
    """``--solver``'s help names every back end of the table, with its doc, and no other."""
    from skyquery.routing.backends import BACKENDS

    code, out, _ = cli("route", "--help")
    assert code == 0
    options = " ".join(out.split()).split("Options:")[1]
    section = options[options.index("--solver") : options.index("--time-limit")]
    assert re.findall(r"(\w+) = ", section) == list(BACKENDS)
    for entry in BACKENDS.values():
        assert entry.doc in section
