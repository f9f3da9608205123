"""bench/detect_memory.py: the /proc status parser and the objects-in-view counter."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _bench() -> ModuleType:
    sys.path.insert(0, str(ROOT / "bench"))
    spec = importlib.util.spec_from_file_location(
        "_bench_detect_memory", ROOT / "bench" / "detect_memory.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


dm = _bench()

STATUS = """Name:\tpython
State:\tR (running)
VmPeak:\t 2103412 kB
VmHWM:\t  912340 kB
VmRSS:\t  845120 kB
RssAnon:\t  800000 kB
"""


def test_vm_rss_reads_the_vmrss_line() -> None:
    """VmRSS is read (not VmHWM or VmPeak), in KiB."""
    assert dm.vm_rss_kib(STATUS) == 845120


def test_vm_rss_of_a_zombie_is_none() -> None:
    """A process that exited and is not reaped has no VmRSS line: None."""
    assert dm.vm_rss_kib("Name:\tpython\nState:\tZ (zombie)\n") is None


def test_vm_rss_rejects_another_unit() -> None:
    """A unit other than kB is an error, not a misread number."""
    with pytest.raises(ValueError, match="kB"):
        dm.vm_rss_kib("VmRSS:\t 12 MB\n")


def test_vm_rss_of_this_process() -> None:
    """The parser reads this process's own /proc status (Linux): a plausible RSS."""
    if not Path(f"/proc/{os.getpid()}/status").is_file():
        pytest.skip("no /proc")
    kib = dm.vm_rss_kib(Path(f"/proc/{os.getpid()}/status").read_text())
    assert kib is not None and 10_000 < kib < 50_000_000


def test_objects_in_view_counts_empty_frames() -> None:
    """4 frames, rows in frames 0, 0, 0, 2, 2 (frames 1 and 3 empty): mean 5/4, by class."""
    fi = np.array([0, 0, 0, 2, 2])
    cls = np.array(["car", "pedestrian", "pedestrian", "car", "pedestrian"], dtype=object)
    got = dm.objects_in_view(fi, cls, 4)
    assert got == {"mean": 1.25, "min": 0.0, "max": 3.0, "mean_car": 0.5, "mean_pedestrian": 0.75}


def test_objects_in_view_keeps_only_the_selected_rows() -> None:
    """With ``keep``, only the kept rows count; a class with none kept is absent."""
    fi = np.array([0, 0, 1, 1])
    cls = np.array(["car", "cyclist", "car", "car"], dtype=object)
    keep = np.array([True, False, True, False])
    got = dm.objects_in_view(fi, cls, 2, keep)
    assert got == {"mean": 1.0, "min": 1.0, "max": 1.0, "mean_car": 1.0}


def test_objects_in_view_needs_frames() -> None:
    """Zero frames is an error (no mean to take)."""
    with pytest.raises(ValueError, match="n_frames"):
        dm.objects_in_view(np.zeros(0, np.int64), np.zeros(0, object), 0)


def test_measure_reports_the_childs_own_peak(tmp_path: Path) -> None:
    """A child that holds 200 MiB reports a peak of at least that, and samples over time."""
    code = "import time; b = bytearray(200 * 2**20); b[::4096] = b'x' * len(b[::4096]); "
    code += "time.sleep(0.6)"
    r = dm.measure([sys.executable, "-c", code], tmp_path / "log")
    assert 200 <= r["peak_mib"] < 400
    assert len(r["rss_mib"]) >= 2 and max(r["rss_mib"]) >= 200


def test_measure_is_not_the_parents_peak(tmp_path: Path) -> None:
    """A small child of a parent holding 400 MiB reports its own peak, not the parent's."""
    big = bytearray(400 * 2**20)
    big[::4096] = b"x" * len(big[::4096])
    r = dm.measure([sys.executable, "-c", "pass"], tmp_path / "log")
    assert r["peak_mib"] < 100
    assert big[4096] == ord("x")


def test_measure_fails_on_a_failing_child(tmp_path: Path) -> None:
    """A child that exits non-zero stops the bench with its output."""
    with pytest.raises(SystemExit, match="boom"):
        dm.measure(
            [sys.executable, "-c", "import sys; print('boom'); sys.exit(3)"], tmp_path / "log"
        )
