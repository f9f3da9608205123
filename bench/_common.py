"""Helpers shared by the benchmark scripts: targets, machine info, results files.

Each script builds its targets with :func:`target` (``met`` is computed from the value
and the goal, never written by hand) and saves them with :func:`write_results`, which
writes ``bench/results/<name>.json`` beside a plot the script saves with
:func:`results_path`. Every results file says by which command it was made (``how``, the
script's command line) and when (``when_utc``).
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path
from typing import Any

RESULTS_DIR = Path(__file__).resolve().parent / "results"
ROOT = Path(__file__).resolve().parents[1]
#: Top-level keys that :func:`write_results` writes itself.
_OWN_KEYS = frozenset({"name", "how", "when_utc", "quick", "cores", "machine", "targets"})

#: Comparison kinds: the value must be at most / at least / equal to the goal.
_COMPARE = {
    "<=": lambda v, g: v <= g,
    ">=": lambda v, g: v >= g,
    "<": lambda v, g: v < g,
    ">": lambda v, g: v > g,
    "==": lambda v, g: v == g,
}


class StageClock:
    """A pipeline progress callback that keeps when each stage first and last reported."""

    def __init__(self) -> None:
        self.first: dict[str, float] = {}
        self.last: dict[str, float] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        now = time.perf_counter()
        self.first.setdefault(stage, now)
        self.last[stage] = now

    def span_s(self, stage: str) -> float:
        """Seconds from a stage's first report to its last (0 for a stage never seen)."""
        return self.last.get(stage, 0.0) - self.first.get(stage, 0.0)


def target(name: str, value: float, goal: float, unit: str, compare: str = "<=") -> dict[str, Any]:
    """One entry of a results file's ``"targets"`` list, with ``met`` computed."""
    if compare not in _COMPARE:
        raise ValueError(f"compare must be one of {sorted(_COMPARE)}, got {compare!r}")
    return {
        "name": name,
        "value": float(value),
        "goal": float(goal),
        "unit": unit,
        "compare": compare,
        "met": bool(_COMPARE[compare](float(value), float(goal))),
    }


def machine() -> dict[str, Any]:
    """What ran the benchmark: core counts, CPU, Python, platform, time."""
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {
        "cpu_count": os.cpu_count(),
        "usable_cores": affinity,
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "when_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def results_path(name: str, suffix: str) -> Path:
    """``bench/results/<name><suffix>``, creating the folder."""
    RESULTS_DIR.mkdir(parents=True, exist_ok=True)
    return RESULTS_DIR / f"{name}{suffix}"


def command_line(argv: list[str] | None = None) -> str:
    """The command that runs this process, as ``python bench/<script>.py [args]``.

    ``argv`` defaults to ``sys.argv``; a script path inside the repository is written
    relative to its root, so that the command runs from there.
    """
    args = list(sys.argv if argv is None else argv)
    if args and args[0]:
        script = Path(args[0]).resolve()
        if script.is_relative_to(ROOT):
            args[0] = script.relative_to(ROOT).as_posix()
    return shlex.join(["python", *args])


def write_results(name: str, *, quick: bool, targets: list[dict[str, Any]], **extra: Any) -> Path:
    """Write ``bench/results/<name>.json`` with the command that made it, its time, the
    targets, the quick flag and machine info.

    Raises
    ------
    ValueError
        ``extra`` names a key that this function writes itself.
    """
    clash = sorted(_OWN_KEYS & extra.keys())
    if clash:
        raise ValueError(f"write_results writes {clash} itself")
    out = results_path(name, ".json")
    info = machine()
    doc = {
        "name": name,
        "how": command_line(),
        "when_utc": info["when_utc"],
        "quick": bool(quick),
        "cores": info["usable_cores"] or info["cpu_count"],
        "machine": info,
        "targets": targets,
        **extra,
    }
    out.write_text(json.dumps(doc, indent=2, default=float) + "\n")
    return out
