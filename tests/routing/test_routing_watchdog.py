"""The routing watchdog: results pass through, a hang is stopped, no lock is inherited."""

from __future__ import annotations

import json
import logging
import os
import pickle
import subprocess
import sys
import threading
import time
from functools import partial
from pathlib import Path

import pytest

import watchdog_helpers as jobs
from skyquery.routing.solve_ortools import deadline_s
from skyquery.routing.watchdog import run_with_deadline


def test_result_comes_back_from_the_worker() -> None:
    """Routes (lists of ints) travel back unchanged."""
    routes = [[3, 1, 2], [], [7]]
    assert run_with_deadline(partial(jobs.echo, routes), 5.0) == routes


def test_the_worker_is_another_process_and_is_reused() -> None:
    first = run_with_deadline(os.getpid, 5.0)
    assert first is not None and first != os.getpid()
    assert run_with_deadline(os.getpid, 5.0) == first


def test_a_search_past_its_deadline_is_stopped(caplog: pytest.LogCaptureFixture) -> None:
    """An endless loop gives None at the deadline; the next job gets a fresh worker."""
    before = run_with_deadline(os.getpid, 5.0)
    t0 = time.monotonic()
    with caplog.at_level(logging.WARNING):
        assert run_with_deadline(jobs.spin, 0.3) is None
    assert 0.3 <= time.monotonic() - t0 < 3.0
    assert "ran past its 0.30 s deadline" in caplog.text
    after = run_with_deadline(os.getpid, 5.0)
    assert after is not None and after != before


def test_a_job_that_raises_gives_none_and_keeps_the_worker(
    caplog: pytest.LogCaptureFixture,
) -> None:
    before = run_with_deadline(os.getpid, 5.0)
    with caplog.at_level(logging.WARNING):
        assert run_with_deadline(jobs.boom, 5.0) is None
    assert "ValueError: inside the worker" in caplog.text
    assert run_with_deadline(os.getpid, 5.0) == before


def test_a_worker_that_dies_gives_none(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING):
        assert run_with_deadline(jobs.die, 5.0) is None
    assert "worker process died (exit status 3)" in caplog.text
    assert run_with_deadline(partial(jobs.echo, 7), 5.0) == 7


def test_a_lock_held_by_another_thread_is_not_inherited() -> None:
    """The CI failure of stop 25: a fork of a threaded caller copies held locks.

    A thread of this process holds ``LOCK`` while the job takes it. A forked child would
    inherit the lock held and wait until its deadline (None); the exec'd worker has its own.
    """
    taken, release = threading.Event(), threading.Event()

    def hold() -> None:
        with jobs.LOCK:
            taken.set()
            release.wait(10.0)

    t = threading.Thread(target=hold)
    t.start()
    try:
        assert taken.wait(5.0)
        assert run_with_deadline(jobs.under_lock, 5.0) == 42
    finally:
        release.set()
        t.join()


def test_a_lambda_is_refused_before_any_worker_runs() -> None:
    """The job must be importable by name; a lambda fails with pickle's own error."""
    with pytest.raises((pickle.PicklingError, AttributeError)):
        run_with_deadline(lambda: 1, 5.0)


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
