"""The experiment driver: jobs, the drone ratio, and the schedule-sim command."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from skyquery.cli.schedule_sim import parse_drones
from skyquery.errors import ParamError
from skyquery.experiments.scheduling import (
    ExperimentParams,
    ScheduleParams,
    drones_needed,
    drones_ratio,
)
from skyquery.experiments.scheduling.experiment import ExperimentResult, jobs


def test_drones_needed_interpolates_a_monotone_curve() -> None:
    """Error 4 between (2 drones, 6) and (4 drones, 2) needs 3 drones; bumps are flattened."""
    assert drones_needed([1, 2, 4], [10.0, 6.0, 2.0], 4.0) == 3.0
    assert drones_needed([1, 2, 4], [10.0, 6.0, 2.0], 11.0) == 1.0
    assert math.isnan(drones_needed([1, 2, 4], [10.0, 6.0, 2.0], 1.0))
    # 3 drones worse than 2: the running minimum keeps 6.0 at 3, so error 5 needs 3.5.
    assert drones_needed([1, 2, 3, 4], [10.0, 6.0, 7.0, 4.0], 5.0) == 3.5


def test_drones_ratio_hand_case() -> None:
    """TTL errors 8, 6, 4 at 1, 2, 4 drones; ours 6, 4, 2: ratios 1 (bound), 2, 2 -> 2."""
    r = drones_ratio([1, 2, 4], [8.0, 6.0, 4.0], [6.0, 4.0, 2.0])
    assert r.per_k == (1.0, 2.0, 2.0)
    assert r.lower_bound == (True, False, False)
    assert r.kind == ("lower", "measured", "measured")
    assert r.ratio == 2.0
    r3 = drones_ratio([1, 2, 3, 6], [9.0, 6.0, 4.0, 2.0], [4.0, 2.0, 1.0, 0.5])
    # 6 drones of TTL (error 2) = 2 of ours; 3 (error 4) = 1 of ours; 2 (error 6) <= 1.
    assert r3.per_k == (1.0, 2.0, 3.0, 3.0)
    assert r3.kind == ("lower", "lower", "measured", "measured")
    # The median of the measured ratios alone (with the bounds it would be 2.5).
    assert r3.ratio == 3.0


def test_ratio_without_the_baseline_is_a_clear_error() -> None:
    """A run without TTLRates has no drone ratio: one line naming what is missing."""
    res = ExperimentResult(
        (1, 2), {"ForecastRates": {"total": [3.0, 2.0]}, "PredictOnly": {"total": [4.0, 3.0]}},
        {}, "test",
    )  # fmt: skip
    with pytest.raises(ParamError, match=r"needs TTLRates runs of 'total', got runs of "
                       r"\['ForecastRates', 'PredictOnly'\]"):  # fmt: skip
        res.ratio("total")
    assert "ratios" not in res.to_dict()


def test_jobs_share_ttl_flights_with_predictonly() -> None:
    """Per fleet: one TTL run scored two ways, one TTLRates-retire, one ConstRates, one
    ForecastRates per objective."""
    js = jobs(ExperimentParams(drones=(2,), sim=ScheduleParams()))
    keys = [j.key for j in js]
    assert keys == [
        "TTLRates/2",
        "TTLRates-retire/2",
        "ConstRates/2",
        "ForecastRates:counts/2",
        "ForecastRates:open/2",
        "ForecastRates:total/2",
    ]
    assert js[0].params.estimates == ("latest", "forecast")
    assert js[1].params.rates == "TTLRates-retire" and js[1].params.estimates == ("latest",)
    assert js[4].params.objective == "open" and js[4].params.objectives == ("open",)
    assert all(j.params.n_drones == 2 for j in js)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"drones": ()}, "drones must be integers >= 1"),
        ({"drones": (0.3,)}, "expected a fleet size that is a whole number >= 1 or a fraction"),
        ({"drones": (1.5,)}, "fraction 1/m \\(m = 2..16\\), got 1.5"),
        ({"drones": (1, 1)}, "drones must not repeat"),
        ({"policies": ("Greedy",)}, "policies must be among"),
        ({"workers": 0}, "workers must be an integer >= 1"),
    ],
)
def test_experiment_params_errors(kwargs: dict[str, Any], match: str) -> None:
    """Bad experiment parameters fail with a message naming the parameter."""
    with pytest.raises(ParamError, match=match):
        ExperimentParams(**kwargs)


@pytest.mark.parametrize(
    ("text", "expected"),
    [("1..6", (1, 2, 3, 4, 5, 6)), ("2,4", (2, 4)), ("3", (3,))],
)
def test_parse_drones(text: str, expected: tuple[int, ...]) -> None:
    """--drones accepts N, LO..HI and lists."""
    assert parse_drones(text) == expected


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--drones", "0"], "--drones expects N, LO..HI or a list"),
        (["--drones", "4..2"], "--drones expects a range like 1..6"),
        (["--policy", "Greedy"], "--policy expects one of ForecastRates"),
        (["--weeks", "0"], "expected --weeks in (0, 52], got 0"),
        (["--city", "paris"], "city must be one of"),
        (["--settings", "best"], "--settings expects tuned or uniform, got 'best'"),
        (["--route-iterations", "-5"], "--route-iterations expects an integer >= 0, got -5"),
    ],
)
def test_schedule_sim_cli_errors(cli: Any, args: list[str], match: str) -> None:
    """Bad options exit 2 with one error line."""
    code, _out, err = cli("schedule-sim", "--city", "synthetic", *args)
    assert code == 2
    assert match in err


def test_schedule_sim_cli_writes_results(cli: Any, tmp_path: Path) -> None:
    """A short synthetic run writes the JSON (errors per fleet) and the plot."""
    code, out, err = cli(
        "schedule-sim", "--city", "synthetic", "--drones", "1", "--weeks", "0.01",
        "--warmup-days", "0", "--policy", "TTLRates", "--out", str(tmp_path),
    )  # fmt: skip
    assert code == 0, err
    doc = json.loads((tmp_path / "schedule.json").read_text())
    assert doc["drones"] == [1]
    assert list(doc["errors"]) == ["TTLRates"]
    assert sorted(doc["errors"]["TTLRates"]) == ["counts", "open", "total"]
    assert doc["flights"]["TTLRates/1"]["max_over_battery_s"] <= 0.0
    assert (tmp_path / "schedule.png").stat().st_size > 1000
    assert "TTLRates" in out


@pytest.mark.parametrize("settings", ["tuned", "uniform"])
def test_schedule_sim_cli_forecast_settings(cli: Any, tmp_path: Path, settings: str) -> None:
    """--settings is recorded, and ForecastRates runs one version per objective under it."""
    code, _out, err = cli(
        "schedule-sim", "--city", "synthetic", "--drones", "1", "--weeks", "0.01",
        "--warmup-days", "0", "--policy", "ForecastRates", "--settings", settings,
        "--out", str(tmp_path),
    )  # fmt: skip
    assert code == 0, err
    doc = json.loads((tmp_path / "schedule.json").read_text())
    assert doc["settings"] == settings
    assert sorted(doc["errors"]["ForecastRates"]) == ["counts", "open", "total"]
    assert sorted(k for k in doc["flights"]) == [
        "ForecastRates:counts/1", "ForecastRates:open/1", "ForecastRates:total/1",
    ]  # fmt: skip


def test_schedule_sim_cli_route_iterations_reproduce(cli: Any, tmp_path: Path) -> None:
    """Two runs with --route-iterations give identical errors; 0 keeps the wall clock alone."""
    docs = []
    for k, iters in enumerate(["40", "40", "0"]):
        out = tmp_path / str(k)
        code, _out, err = cli(
            "schedule-sim", "--city", "synthetic", "--drones", "2", "--weeks", "0.02",
            "--warmup-days", "0", "--policy", "ForecastRates", "--route-iterations", iters,
            "--time-limit", "0.05" if iters == "0" else "20", "--out", str(out),
        )  # fmt: skip
        assert code == 0, err
        docs.append(json.loads((out / "schedule.json").read_text()))
    assert docs[0]["errors"] == docs[1]["errors"]
    assert sorted(docs[2]["errors"]["ForecastRates"]) == ["counts", "open", "total"]


def test_log_axis_labels_only_2_3_5_minor_ticks() -> None:
    """The total's log axis labels minor ticks at 2, 3 and 5 times a power of ten only."""
    from skyquery.experiments.scheduling.experiment import _minor_label

    got = [_minor_label(v) for v in (20.0, 30.0, 40.0, 50.0, 60.0, 200.0, 0.03, 0.0)]
    assert got == ["20", "30", "", "50", "", "200", "0.03", ""]
