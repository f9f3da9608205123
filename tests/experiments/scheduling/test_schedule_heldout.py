"""Issue 22's pieces: the held-out split, the ratio's bounds, time-sharing, checkpoints."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import skyquery.experiments.scheduling.experiment as experiment
from skyquery.errors import ParamError
from skyquery.experiments.scheduling import (
    ExperimentParams,
    ScheduleParams,
    SyntheticCityParams,
    drones_ratio,
    run_experiment,
    simulate,
    synthetic_city,
)
from skyquery.experiments.scheduling.cities import load_city, parking_available
from skyquery.experiments.scheduling.experiment import fleet_parts, jobs
from skyquery.experiments.scheduling.parking import OccupancySeries
from skyquery.experiments.scheduling.split import (
    SPLITS,
    Split,
    half_mask,
    lot_half,
    month_window_s,
)


def test_the_lot_split_is_deterministic_disjoint_and_covers_every_lot() -> None:
    """Every id falls in exactly one half, the same one every time and whatever else is
    in the list; 2000 ids split about evenly."""
    ids = np.asarray([f"lot-{i}" for i in range(2000)])
    halves = lot_half(ids)
    assert set(halves.tolist()) == {"tune", "report"}
    assert (lot_half(ids) == halves).all()
    tune, report = half_mask(ids, "tune"), half_mask(ids, "report")
    assert not (tune & report).any() and (tune | report).all()
    assert half_mask(ids, "all").all()
    # One lot's half does not depend on the others.
    assert [lot_half([x])[0] for x in ids[:20]] == halves[:20].tolist()
    # A hash bit: a binomial(2000, 1/2) count, within 4 standard deviations of 1000.
    assert abs(int(tune.sum()) - 1000) < 4 * math.sqrt(500)
    # Known answers of the rule (sha256 of the salted id, lowest bit).
    assert lot_half(["a", "b", "c", "d"]).tolist() == ["report", "tune", "tune", "report"]
    with pytest.raises(ParamError, match="expected a half among"):
        half_mask(ids, "train")


def test_month_windows_are_local_midnights() -> None:
    """March 2021 starts at 23:00 UTC on 28 Feb (CET); April at 22:00 UTC on 31 March (CEST)."""
    assert month_window_s(2021, 3) == (1614553200.0, 1617228000.0)
    assert month_window_s(2021, 4) == (1617228000.0, 1619820000.0)
    with pytest.raises(ParamError, match=r"expected a month in 1\.\.12, got 13"):
        month_window_s(2021, 13)


def test_a_split_keeps_its_half_and_its_month() -> None:
    """A hand series of four lots over 28 Feb .. 2 April: the split keeps its lots, its month."""
    t0 = 1614470400.0  # 2021-02-28 00:00 UTC
    step = 6 * 3600.0
    n_t = 4 * 34
    ids = np.asarray(["a", "b", "c", "d"])
    occ = np.tile(np.arange(n_t, dtype=np.float32), (4, 1))
    series = OccupancySeries(ids, np.full(4, 100), np.ones(4, bool), t0, step, occ)
    tune = Split("tune", "tune", (2021, 3), 0, 0).apply(series)
    assert tune.place_ids.tolist() == ["b", "c"]
    start, end = month_window_s(2021, 3)
    assert tune.t0_s >= start and tune.times_s[-1] < end
    # Samples at 0, 6, 12, 18 h UTC; March runs 28 Feb 23:00 .. 31 Mar 22:00 UTC: 31 x 4.
    assert tune.t0_s == 1614556800.0 and tune.n_times == 31 * 4
    report = Split("heldout", "report", (2021, 4), 7, 7).apply(series)
    assert report.place_ids.tolist() == ["a", "d"] and report.t0_s == 1617235200.0
    with pytest.raises(ParamError, match=r"expected data in 2021-06, found none"):
        Split("x", "report", (2021, 6), 0, 0).apply(series)
    with pytest.raises(ParamError, match="expected lots among"):
        Split("x", "half", None, 0, 0)


def test_the_synthetic_city_refuses_a_split() -> None:
    """A split needs car parks: the synthetic city says so in one line."""
    with pytest.raises(ParamError, match="expected the parking city for the 'heldout' split"):
        load_city("synthetic", days=0.1, split=SPLITS["heldout"])


@pytest.mark.skipif(not parking_available(), reason="the shared parking data are absent")
def test_the_real_split_halves_the_car_parks() -> None:
    """The 653 real car parks split 340 (tune) / 313 (report); each city has its month."""
    from skyquery.experiments.scheduling.cities import default_data_dir
    from skyquery.experiments.scheduling.parking import load_occupancy

    series = load_occupancy(default_data_dir())
    halves = lot_half(series.place_ids)
    assert len(series) == 653
    assert (int((halves == "tune").sum()), int((halves == "report").sum())) == (340, 313)
    held = SPLITS["heldout"].apply(series)
    assert set(held.place_ids.tolist()) == set(series.place_ids[halves == "report"].tolist())
    assert month_window_s(2021, 4)[0] <= held.t0_s < month_window_s(2021, 4)[0] + 900.0


def test_the_ratio_with_bounds_on_both_sides() -> None:
    """Hand curves at 1/2..8 drones: a lower bound at 1/2, an upper bound at 8, and the
    median of the three measured ratios only."""
    drones = [0.5, 1, 2, 4, 8]
    base = [10.0, 8.0, 6.0, 2.25, 1.0]
    ours = [8.0, 5.0, 3.0, 1.5, 1.2]
    r = drones_ratio(drones, base, ours)
    # 1: error 8 = ours at 1/2 -> 2. 2: error 6, 2/3 of the way from 8 (1/2) to 5 (1) ->
    # 5/6 drones -> 2.4. 4: error 2.25, half way from 3 (2) to 1.5 (4) -> 3 -> 4/3.
    assert r.kind == ("lower", "measured", "measured", "measured", "upper")
    assert r.per_k == pytest.approx((1.0, 2.0, 2.4, 4 / 3, 1.0))
    assert r.ratio == 2.0  # the bounds in the median would give 4/3
    d = r.to_dict()
    assert d["lower_bounds"] == {"0.5": 1.0} and d["upper_bounds"] == {"8": 1.0}
    assert d["measured"] == pytest.approx({"1": 2.0, "2": 2.4, "4": 4 / 3})


def test_both_curves_get_the_same_running_minimum() -> None:
    """A baseline that worsens from 2 to 3 drones: monotone, 3 drones keep 2 drones' error 3
    (ours needs 1.5, ratio 2); raw, its 3.5 needs 1.25 (ratio 2.4)."""
    drones, base, ours = [1, 2, 3], [6.0, 3.0, 3.5], [4.0, 2.0, 1.0]
    mono = drones_ratio(drones, base, ours)
    raw = drones_ratio(drones, base, ours, monotone=False)
    assert mono.per_k[2] == pytest.approx(2.0) and raw.per_k[2] == pytest.approx(2.4)
    assert mono.monotone and not raw.monotone


def test_missing_runs_give_no_ratio_at_that_fleet() -> None:
    """A NaN (a run not made) is left out of both curves."""
    r = drones_ratio([1, 2, 4], [8.0, float("nan"), 4.0], [6.0, 4.0, float("nan")])
    assert r.kind == ("lower", "missing", "measured")
    assert r.per_k[2] == pytest.approx(2.0)


def test_fleet_fractions_are_time_shared_drones() -> None:
    """Half a drone is one drone flying one sortie in two; jobs say so."""
    assert fleet_parts(0.5) == (1, 2) and fleet_parts(4) == (4, 1)
    js = {j.key: j.params for j in jobs(ExperimentParams(drones=(0.5, 2), policies=("TTLRates",)))}
    assert (js["TTLRates/0.5"].n_drones, js["TTLRates/0.5"].sortie_every) == (1, 2)
    assert js["TTLRates/0.5"].fleet == 0.5 and js["TTLRates/2"].fleet == 2.0
    with pytest.raises(ParamError, match="sortie_every must be an integer >= 1, got 0"):
        ScheduleParams(sortie_every=0)


def _city() -> Any:
    return synthetic_city(SyntheticCityParams(n_side=3, days=0.5, step_s=600.0))


def test_the_time_shared_drone_flies_every_other_sortie() -> None:
    """One drone over 12 h: full-time it takes off again after each recharge; time-shared
    it also lends out one sortie as long as its own flight and recharge, so it flies half
    the sorties."""
    city = _city()
    p = ScheduleParams(duration_s=12 * 3600.0, warmup_s=0.0, route_iterations=20)
    full = simulate(city, p)
    half = simulate(city, ScheduleParams(**{**p.__dict__, "sortie_every": 2}))
    gap_full = full.flight_takeoff_s[1:] - full.flight_land_s[:-1]
    gap_half = half.flight_takeoff_s[1:] - half.flight_land_s[:-1]
    assert gap_full == pytest.approx(np.full(len(gap_full), p.recharge_s))
    lent = half.flight_duration_s[:-1] + p.recharge_s
    assert gap_half == pytest.approx(p.recharge_s + lent)
    n_full, n_half = len(full.flight_drone), len(half.flight_drone)
    assert n_full >= 6 and abs(n_half - n_full / 2) <= 1


def _params() -> ExperimentParams:
    sim = ScheduleParams(duration_s=6 * 3600.0, warmup_s=3600.0, route_iterations=20)
    return ExperimentParams(
        drones=(0.5, 1),
        policies=("ForecastRates", "TTLRates", "TTLRates-retire"),
        objectives=("counts",),
        sim=sim,
    )


def test_a_resumed_run_equals_an_uninterrupted_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Stopped in its second run, then resumed from the checkpoints: the resumed run
    simulates only what was not finished and gives the same table, to every digit."""
    city, params = _city(), _params()
    whole = run_experiment(city, params).to_dict()
    per_job = params.sim.duration_s or 0.0

    class StopRunError(Exception):
        pass

    def stop_in_second(done_s: float, _total_s: float) -> None:
        if done_s > 1.5 * per_job:
            raise StopRunError

    with pytest.raises(StopRunError):
        run_experiment(city, params, stop_in_second, checkpoint=tmp_path)
    assert len(list(tmp_path.glob("*.json"))) == 1
    calls: list[str] = []
    real = experiment.simulate

    def counting(truth: Any, p: ScheduleParams, tick: Any = None) -> Any:
        calls.append(p.rates)
        return real(truth, p, tick)

    monkeypatch.setattr(experiment, "simulate", counting)
    resumed = run_experiment(city, params, checkpoint=tmp_path).to_dict()
    assert len(calls) == len(jobs(params)) - 1
    assert json.dumps(resumed, sort_keys=True) == json.dumps(whole, sort_keys=True)
    # A third run reads everything back and simulates nothing.
    calls.clear()
    again = run_experiment(city, params, checkpoint=tmp_path).to_dict()
    assert calls == [] and json.dumps(again, sort_keys=True) == json.dumps(whole, sort_keys=True)


def test_a_checkpoint_of_other_settings_is_not_reused(tmp_path: Path) -> None:
    """Another routing seed is another run: its digest differs, so nothing is read back."""
    city, params = _city(), _params()
    ck = experiment.Checkpoint(tmp_path, experiment.truth_digest(city))
    job = jobs(params)[0]
    other = experiment.Job(job.key, ScheduleParams(**{**job.params.__dict__, "seed": 5}))
    ck.save(job, {"mae": {}, "flights": {}})
    assert ck.load(job) == {"mae": {}, "flights": {}}
    assert ck.load(other) is None


def test_a_stopped_run_lists_what_is_missing() -> None:
    """With a deadline already past nothing runs: every job is missing, every error NaN."""
    res = run_experiment(_city(), _params(), stop_at_s=0.0)
    assert list(res.missing) == [j.key for j in jobs(_params())]
    assert all(math.isnan(e) for e in res.errors["TTLRates"]["counts"])
    assert res.ratio("counts").kind == ("missing", "missing")


def test_policy_order_runs_whole_curves_first(monkeypatch: pytest.MonkeyPatch) -> None:
    """``order="policy"``: every fleet of TTLRates, then of ForecastRates, then of
    TTLRates-retire (the runs a ratio needs first)."""
    calls: list[tuple[str, float]] = []
    real = experiment.simulate

    def counting(truth: Any, p: ScheduleParams, tick: Any = None) -> Any:
        calls.append((p.rates, p.fleet))
        return real(truth, p, tick)

    monkeypatch.setattr(experiment, "simulate", counting)
    run_experiment(_city(), _params(), order="policy")
    assert calls == [
        ("TTLRates", 0.5), ("TTLRates", 1.0), ("ForecastRates", 0.5), ("ForecastRates", 1.0),
        ("TTLRates-retire", 0.5), ("TTLRates-retire", 1.0),
    ]  # fmt: skip
    with pytest.raises(ParamError, match="order must be 'fleet' or 'policy', got 'size'"):
        run_experiment(_city(), _params(), order="size")


@pytest.mark.parametrize(("span_s", "kept"), [(0.0, 0.0), (43200.0, 6.0)])
def test_ttlrates_retire_keeps_a_cell_seen_empty_within_its_span(
    span_s: float, kept: float
) -> None:
    """Two empty visits 1 h apart: TTLRates retires the cell (priority 0); TTLRates-retire
    keeps it at rate 1 until the empty visits span 12 h (6 h since its visit: 6), and
    retires it like TTLRates with a span of 0. The busy cell, seen 1 h ago, has 1 either way."""
    from skyquery.experiments.scheduling import ScheduleProgram
    from skyquery.geo.grid import Grid

    t0 = 1_600_000_000.0
    grid = Grid((0.0, 0.0), 512.0, (1, 2))
    prog = ScheduleProgram(
        grid, t0, ttl=2, model="SimpleGaussian", horizon_s=3600.0, retire_span_s=span_s
    )
    t = t0 + 3600.0 * np.arange(7)
    prog.deliver(np.zeros(7, np.int64), t, np.array([0, 2, 0, 2, 0, 2, 1.0]), np.zeros(7))
    prog.deliver(np.ones(2, np.int64), t[:2], np.zeros(2), np.zeros(2))
    now = t0 + 7 * 3600.0
    assert prog.priorities("TTLRates", now).tolist() == pytest.approx([1.0, 0.0])
    assert prog.priorities("TTLRates-retire", now).tolist() == pytest.approx([1.0, kept])
