"""bench/_common.py: ``met`` from each compare kind, and what every results file records."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import _common
from _common import command_line, target, write_results

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("value", "goal", "compare", "met"),
    [
        (2.0, 3.0, "<=", True),
        (3.0, 3.0, "<=", True),
        (3.5, 3.0, "<=", False),
        (3.5, 3.0, ">=", True),
        (3.0, 3.0, ">=", True),
        (2.9, 3.0, ">=", False),
        (11, 11, "==", True),
        (10, 11, "==", False),
        (0.1, 0.0, ">", True),
        (0.0, 0.0, ">", False),
        (-0.1, 0.0, "<", True),
        (0.0, 0.0, "<", False),
    ],
)
def test_target_met_for_each_compare_kind(
    value: float, goal: float, compare: str, met: bool
) -> None:
    t = target("x", value, goal, "u", compare)
    assert t == {
        "name": "x",
        "value": float(value),
        "goal": float(goal),
        "unit": "u",
        "compare": compare,
        "met": met,
    }


def test_target_compares_at_most_by_default() -> None:
    assert target("x", 1.0, 2.0, "s")["compare"] == "<="
    assert target("x", 2.5, 2.0, "s")["met"] is False


@pytest.mark.parametrize("compare", ["=<", "=", "!=", "ge"])
def test_target_refuses_an_unknown_compare(compare: str) -> None:
    with pytest.raises(ValueError, match="compare must be one of"):
        target("x", 1.0, 1.0, "u", compare)


def test_command_line_is_relative_to_the_repository(monkeypatch: pytest.MonkeyPatch) -> None:
    assert command_line([str(ROOT / "bench" / "track.py"), "--quick"]) == (
        "python bench/track.py --quick"
    )
    monkeypatch.chdir(ROOT / "bench")
    assert command_line(["engine.py"]) == "python bench/engine.py"
    assert command_line(["/elsewhere/x.py", "a b"]) == "python /elsewhere/x.py 'a b'"


def test_write_results_records_how_when_quick_and_targets(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(_common, "RESULTS_DIR", tmp_path / "results")
    monkeypatch.setattr(sys, "argv", [str(ROOT / "bench" / "track.py"), "--quick"])
    targets = [target("speed-up", 3.4, 3.0, "x", ">="), target("run", 40.0, 30.0, "s")]
    out = write_results("demo", quick=True, targets=targets, frames=5500)
    assert out == tmp_path / "results" / "demo.json"
    doc = json.loads(out.read_text())
    assert doc["name"] == "demo"
    assert doc["how"] == "python bench/track.py --quick"
    assert doc["quick"] is True
    assert doc["targets"] == targets
    assert [t["met"] for t in doc["targets"]] == [True, False]
    assert doc["frames"] == 5500
    assert doc["when_utc"] == doc["machine"]["when_utc"]
    assert doc["when_utc"].endswith("Z") and len(doc["when_utc"]) == len("2026-01-01T00:00:00Z")


def test_write_results_quick_false_is_recorded(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(_common, "RESULTS_DIR", tmp_path)
    monkeypatch.setattr(sys, "argv", ["bench/engine.py"])
    monkeypatch.chdir(ROOT)
    doc = json.loads(write_results("demo", quick=False, targets=[]).read_text())
    assert doc["quick"] is False and doc["targets"] == []
    assert doc["how"] == "python bench/engine.py"


def test_write_results_refuses_a_key_it_writes_itself(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(_common, "RESULTS_DIR", tmp_path)
    with pytest.raises(ValueError, match="how"):
        write_results("demo", quick=True, targets=[], how="by hand")
    assert not (tmp_path / "demo.json").exists()
