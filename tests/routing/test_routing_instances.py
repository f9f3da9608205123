"""Readers for the TOP and Tsiligirides orienteering formats, on tiny and real files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from skyquery.errors import RoutingError
from skyquery.routing import read_instance, read_top, read_tsiligirides, solve


def test_top_tiny_header_rows_and_ends(test_data: Path) -> None:
    """A hand-written TOP file gives n, m, tmax, its rows, start = first and end = last row."""
    inst = read_top(test_data / "route_top_tiny.txt")
    assert (inst.n, inst.n_vehicles, inst.tmax) == (5, 2, 10.5)
    assert (inst.start, inst.end) == (0, 4)
    assert inst.xy[2].tolist() == [-3.0, 4.0]
    assert inst.score.tolist() == [0, 10, 20, 15, 0]


def test_tsiligirides_crlf_rows_and_ends(test_data: Path) -> None:
    """A CRLF Tsiligirides file: Tmax and P from line 1, row 0 is the start, row 1 the end."""
    inst = read_instance(test_data / "route_tsiligirides_crlf.txt")
    assert inst.format == "tsiligirides"
    assert (inst.n, inst.n_vehicles, inst.tmax, inst.start, inst.end) == (4, 1, 14.5, 0, 1)
    assert inst.xy[1].tolist() == [10.0, 0.0]


def test_top_row_count_mismatch_is_an_error(test_data: Path) -> None:
    """A TOP file whose n disagrees with its rows names the file and both counts."""
    with pytest.raises(RoutingError, match=r"route_top_row_count_mismatch.txt: expected n = 4"):
        read_top(test_data / "route_top_row_count_mismatch.txt")


def test_missing_instance_file(tmp_path: Path) -> None:
    """A missing file is a RoutingError naming the path."""
    with pytest.raises(RoutingError, match="found nothing at"):
        read_instance(tmp_path / "nope.txt")


@pytest.mark.parametrize("solver", ["ortools", "pyvrp"])
def test_tiny_instances_reach_hand_computed_optima(test_data: Path, solver: str) -> None:
    """TOP tiny: rows 1 and 2 on separate paths (30); Tsiligirides tiny: only row 2 fits (7)."""
    top = read_instance(test_data / "route_top_tiny.txt")
    prob = top.to_problem()
    plan = solve(prob, solver, 0.1)
    assert plan.score == 30
    assert sorted(top.paths(plan, prob)) == [[0, 1, 4], [0, 2, 4]]
    assert plan.routes[0].duration_s == pytest.approx(5 + math.sqrt(18))
    tsi = read_instance(test_data / "route_tsiligirides_crlf.txt")
    prob = tsi.to_problem()
    plan = solve(prob, solver, 0.1)
    assert plan.score == 7
    assert tsi.paths(plan, prob) == [[0, 2, 1]]


def test_real_top_file_read_by_hand(shared_data: Path) -> None:
    """p1.2.a: n 32, m 2, tmax 2.5; first row (10.5, 14.4, 0), last row (11.2, 14.1, 0)."""
    inst = read_instance(shared_data / "routing/chao_top/Set_32_234/p1.2.a.txt")
    assert (inst.format, inst.n, inst.n_vehicles, inst.tmax) == ("top", 32, 2, 2.5)
    assert inst.xy[0].tolist() == [10.5, 14.4] and inst.score[0] == 0
    assert inst.xy[-1].tolist() == [11.2, 14.1] and inst.score[-1] == 0
    assert inst.xy[1].tolist() == [18.0, 15.9] and inst.score[1] == 10
    p3 = read_instance(shared_data / "routing/chao_top/Set_33_234/p3.4.t.txt")
    assert (p3.n, p3.n_vehicles, p3.tmax) == (33, 4, 27.5)


def test_real_tsiligirides_files_read_by_hand(shared_data: Path) -> None:
    """Set 1: 32 rows, Tmax 5, P 1, start (10.5, 14.4), end (11.2, 14.1); set 2 (CRLF): 21 rows."""
    base = shared_data / "routing/tsiligirides"
    inst = read_tsiligirides(base / "set-1/tsiligirides_problem_1_budget_05.txt")
    assert (inst.n, inst.tmax, inst.n_vehicles) == (32, 5.0, 1)
    assert inst.xy[0].tolist() == [10.5, 14.4]
    assert inst.xy[1].tolist() == [11.2, 14.1]
    assert inst.xy[-1].tolist() == [7.3, 18.8] and inst.score[-1] == 10
    s2 = read_instance(base / "set-2/tsiligirides_problem_2_budget_15.txt")
    assert (s2.n, s2.tmax) == (21, 15.0)
    assert s2.xy[0].tolist() == [4.6, 7.1] and s2.xy[1].tolist() == [5.0, 5.6]
    assert read_instance(base / "set-3/tsiligirides_problem_3_budget_015.txt").n == 33


@pytest.mark.parametrize(
    ("name", "optimum"),
    [
        ("set-1/tsiligirides_problem_1_budget_15.txt", 45),
        ("set-2/tsiligirides_problem_2_budget_15.txt", 120),
        ("set-3/tsiligirides_problem_3_budget_015.txt", 170),
    ],
)
def test_small_tsiligirides_reach_proven_optimum(
    shared_data: Path, name: str, optimum: int
) -> None:
    """PyVRP reaches the proven optimum of three small Tsiligirides instances within Tmax."""
    inst = read_instance(shared_data / "routing/tsiligirides" / name)
    plan = solve(inst.to_problem(), "pyvrp", 0.3)
    assert plan.score == optimum
    assert plan.routes[0].duration_s <= inst.tmax
    path = inst.paths(plan, inst.to_problem())[0]
    length = float(np.linalg.norm(np.diff(inst.xy[path], axis=0), axis=1).sum())
    assert length == pytest.approx(plan.routes[0].duration_s)
