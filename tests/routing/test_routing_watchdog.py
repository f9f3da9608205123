"""The forked deadline around OR-Tools' search: results pass through, a hang is stopped."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from skyquery.routing.solve_ortools import deadline_s
from skyquery.routing.watchdog import run_with_deadline


def _spin() -> int:
    while True:  # a search that never returns, like OR-Tools' stuck operator
        pass


def _boom() -> int:
    raise ValueError("inside the child")


def test_result_comes_back_from_the_child() -> None:
    """Routes (lists of ints) travel back unchanged."""
    assert run_with_deadline(lambda: [[3, 1, 2], [], [7]], 5.0) == [[3, 1, 2], [], [7]]


def test_a_search_past_its_deadline_is_stopped() -> None:
    """An endless loop gives None at the deadline, and the child is reaped."""
    t0 = time.monotonic()
    assert run_with_deadline(_spin, 0.3) is None
    assert 0.3 <= time.monotonic() - t0 < 3.0


def test_a_child_that_raises_gives_none() -> None:
    assert run_with_deadline(_boom, 5.0) is None


def test_deadline_hand_values() -> None:
    """The budget plus half of it plus 0.5 s."""
    assert deadline_s(1.0) == 2.0
    assert deadline_s(0.2) == pytest.approx(0.8)


def test_ortools_hang_instance_returns_on_time(shared_data: Path) -> None:
    """p2.2.d (best known 160) hung OR-Tools' all-unperformed start on an idle machine.

    The solve runs in a subprocess so that a hang fails the test instead of the suite.
    With the deadline it returns the optimum within the budget plus the deadline's slack.
    """
    inst = shared_data / "routing/chao_top/Set_21_234/p2.2.d.txt"
    code = (
        "import time, json\n"
        "from skyquery.routing.instances import read_instance\n"
        "from skyquery.routing import solve\n"
        f"p = read_instance({str(inst)!r}).to_problem()\n"
        "t0 = time.perf_counter()\n"
        "plan = solve(p, 'ortools', 3.0)\n"
        "print(json.dumps([plan.score, time.perf_counter() - t0]))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    score, wall_s = json.loads(out.stdout.strip().splitlines()[-1])
    assert score == 160.0
    assert wall_s < 3.0 + deadline_s(3.0)
