"""Helpers shared by the benchmark scripts: targets, machine info, results files.

Each script builds its targets with :func:`target` (``met`` is computed from the value
and the goal, never written by hand) and saves them with :func:`write_results`, which
writes ``bench/results/<name>.json`` beside a plot the script saves with
:func:`results_path`.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path
from typing import Any

RESULTS_DIR = Path(__file__).resolve().parent / "results"

#: Comparison kinds: the value must be at most / at least / equal to the goal.
_COMPARE = {
    "<=": lambda v, g: v <= g,
    ">=": lambda v, g: v >= g,
    "==": lambda v, g: v == g,
}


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


def write_results(name: str, *, quick: bool, targets: list[dict[str, Any]], **extra: Any) -> Path:
    """Write ``bench/results/<name>.json`` with targets, quick flag and machine info."""
    out = results_path(name, ".json")
    doc = {
        "name": name,
        "quick": bool(quick),
        "cores": machine()["usable_cores"] or machine()["cpu_count"],
        "machine": machine(),
        "targets": targets,
        **extra,
    }
    out.write_text(json.dumps(doc, indent=2, default=float) + "\n")
    return out
