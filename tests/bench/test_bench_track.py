"""bench/track.py: the identical-output claim is computed from the run, and written even
when a sequence differs (then it is not met and the script exits non-zero)."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import _common

ROOT = Path(__file__).resolve().parents[2]


def _track_bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("_bench_track_main", ROOT / "bench" / "track.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _fake_mot15(root: Path) -> None:
    """11 sequences of 6 frames, two boxes moving 2 px a frame: ``det/<seq>/det.txt``."""
    for k in range(11):
        rows = [
            f"{f},-1,{10 + 2 * f + 50 * b},{20 + 40 * b},30,60,1,-1,-1,-1"
            for f in range(1, 7)
            for b in range(2)
        ]
        seq = root / "det" / f"SEQ-{k:02d}"
        seq.mkdir(parents=True)
        (seq / "det.txt").write_text("\n".join(rows) + "\n")


def test_first_difference_names_the_first_differing_line() -> None:
    first_difference = _track_bench().first_difference
    assert first_difference("a\nb\n", "a\nb\n") is None
    assert first_difference("a\nb\n", "a\nc\n") == 2
    assert first_difference("a\n", "a\nb\n") == 2
    assert first_difference("", "a\n") == 1


@pytest.mark.parametrize("corrupt", [False, True])
def test_identical_sequences_are_counted_and_written_either_way(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, corrupt: bool
) -> None:
    bench = _track_bench()
    _fake_mot15(tmp_path / "mot15")
    monkeypatch.setattr(bench, "DATA", tmp_path / "mot15")
    monkeypatch.setattr(_common, "RESULTS_DIR", tmp_path / "results")
    monkeypatch.setattr(sys, "argv", [str(ROOT / "bench" / "track.py"), "--quick"])
    ours = bench.ours_track
    calls: list[int] = []

    def ours_maybe_corrupted(frame: np.ndarray, xyxy: np.ndarray) -> tuple[str, float]:
        text, s = ours(frame, xyxy)
        calls.append(1)
        if corrupt and len(calls) == 3:  # the third sequence, SEQ-02
            text += "7,99,0.00,0.00,1.00,1.00,1,-1,-1,-1\n"  # one row the baseline lacks
        return text, s

    monkeypatch.setattr(bench, "ours_track", ours_maybe_corrupted)
    rc = bench.main(["--quick"])
    doc = json.loads((tmp_path / "results" / "track.json").read_text())
    assert (tmp_path / "results" / "track.png").is_file()
    assert doc["how"] == "python bench/track.py --quick" and doc["quick"] is True
    claim = next(t for t in doc["targets"] if t["name"] == "sequences with identical output")
    assert claim["goal"] == 11.0
    seq = doc["sequences"]["SEQ-02"]
    if corrupt:
        assert rc == 1
        assert claim["value"] == 10.0 and claim["met"] is False
        assert seq["identical"] is False
        assert seq["first_difference"] == {"repetition": 0, "line": seq["baseline_rows"] + 1}
        assert all(s["identical"] for k, s in doc["sequences"].items() if k != "SEQ-02")
    else:
        assert rc == 0
        assert claim["value"] == 11.0 and claim["met"] is True
        assert all(s["identical"] for s in doc["sequences"].values())
        assert seq["rows"] == seq["baseline_rows"] > 0
