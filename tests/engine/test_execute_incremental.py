"""Incremental execution: N one-flight batches equal one batch of N flights, row for row."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _engine_world import parking_world, rows

from skyquery.engine import parse_project
from skyquery.engine.execute import Executor, run_plan
from skyquery.engine.plan import plan_project
from skyquery.errors import ParamError

PROGRAM = """\
cars = ObjectDetection(Video, 'groundtruth')
car_traj = ObjectTracking(cars)
stopped = Select(car_traj, displacement < 3)
parked = Select(Merge(stopped), duration > 120)
raw = ToMatrix(parked, Count, 10)
spots = Thin(Aggregate(raw, Sum) > 0)
rates, counts = ForecastRates(raw, SimpleGaussian)
priorities = Aggregate(rates, Priority)
new = ToMatrix(parked, CountNew, 10)
total = Aggregate(new, Sum)
ttl = TTLRates(raw, 2)
"""


def _plan():  # type: ignore[no-untyped-def]
    return plan_project(parse_project([("parking.sky", PROGRAM)]))


def test_one_batch_equals_incremental_batches() -> None:
    """Every named dataframe after 3 one-flight batches equals one 3-flight batch."""
    plan = _plan()
    whole = run_plan(plan, parking_world(), [["f0", "f1", "f2"]])
    step = run_plan(plan, parking_world(), [["f0"], ["f1"], ["f2"]])
    assert set(whole) == set(step)
    for name in whole:
        assert rows(whole[name]) == rows(step[name]), name


def test_parked_car_is_found_only_after_merging_flights() -> None:
    """One flight is too short to be parked; the second flight merges and revises raw."""
    ex = Executor(_plan(), parking_world(), persist=False)
    first = ex.run_batch(["f0"])
    assert len(first["parked"].frame) == 0 and first["raw"].frame.value.max() == 0.0
    second = ex.run_batch(["f1"])
    parked = second["parked"].frame
    assert len(parked) == 1 and parked.duration_s.tolist() == [3659.0]
    # raw now counts the car in the flight-0 observation as well: a revised row is "new".
    raw = second["raw"].frame
    assert sorted(raw.t[raw.value > 0].tolist()) == [29.5, 3629.5]
    assert sorted(second["raw"].new.t[second["raw"].new.value > 0].tolist()) == [29.5, 3629.5]
    assert second["total"].frame.value.max() == 1.0
    assert second["spots"].frame.to_dense()[1, 1] == 1.0


def test_replaying_a_flight_changes_nothing() -> None:
    """A flight that was already processed is skipped: no new rows anywhere."""
    ex = Executor(_plan(), parking_world(), persist=False)
    ex.run_batch(["f0", "f1"])
    again = ex.run_batch(["f1"])
    assert all(len(o.new) == 0 for o in again.values())


def test_restart_carries_on_from_the_state_store() -> None:
    """A new executor on the same state store continues where the old one stopped."""
    plan = _plan()
    ctx = parking_world()
    Executor(plan, ctx).run_batch(["f0"])
    Executor(plan, ctx).run_batch(["f1"])
    resumed = Executor(plan, ctx).run_batch(["f2"])
    whole = run_plan(plan, parking_world(), [["f0", "f1", "f2"]])
    for name in whole:
        assert rows(resumed[name].frame) == rows(whole[name]), name


def test_frame_before_any_batch_is_an_error() -> None:
    """Asking for rows before a batch has run says so."""
    ex = Executor(_plan(), parking_world(), persist=False)
    with pytest.raises(ParamError, match="no batch has run yet"):
        ex.frame("parked")
