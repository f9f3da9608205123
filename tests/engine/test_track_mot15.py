"""SORT on real MOT15 detections: same output as the per-track baseline, and its MOTA."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from skyquery.engine.track import format_mot_tracks, read_mot, track

ROOT = Path(__file__).resolve().parents[2]


def _baseline() -> ModuleType:
    spec = importlib.util.spec_from_file_location("_bench_track", ROOT / "bench" / "track.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("_bench_track", mod)
    spec.loader.exec_module(mod)
    return mod


def _ours(det: Path) -> str:
    m = read_mot(det)
    res = track(m.frame, m.xyxy)
    return format_mot_tracks(res.frame, res.ids, res.xyxy)


@pytest.mark.parametrize("seq", ["TUD-Campus", "TUD-Stadtmitte", "KITTI-17"])
def test_output_equals_the_per_track_baseline(shared_data: Path, seq: str) -> None:
    """Our vectorised SORT writes the same text, row for row, as the per-track baseline."""
    m = read_mot(shared_data / "tracking" / "mot15" / "det" / seq / "det.txt")
    ref, _ = _baseline().reference_track(m.frame, m.xyxy)
    ours = _ours(shared_data / "tracking" / "mot15" / "det" / seq / "det.txt")
    assert ours.count("\n") > 200
    assert ours == ref


@pytest.mark.parametrize(
    ("seq", "least_mota", "switches"),
    [
        # Measured: MOTA 0.6267 (recall 0.685, precision 0.943, 6 switches, 113 misses),
        # which is the published SORT README's TUD-Campus row (MOTA 62.7).
        ("TUD-Campus", 0.626, 6),
        # Measured: MOTA 0.7171, 10 switches.
        ("TUD-Stadtmitte", 0.717, 10),
    ],
)
def test_mota_against_ground_truth(
    shared_data: Path, seq: str, least_mota: float, switches: int
) -> None:
    """motmetrics scores our tracks on the MOT15 ground truth at the measured MOTA."""
    if not hasattr(np, "asfarray"):  # motmetrics 1.4.0 calls it; NumPy 2 removed it
        np.asfarray = lambda a, dtype=np.float64: np.asarray(a, dtype=dtype)  # type: ignore[attr-defined]
    mm = pytest.importorskip("motmetrics")
    import io

    mot15 = shared_data / "tracking" / "mot15"
    gt = mm.io.loadtxt(str(mot15 / "gt" / f"{seq}_gt.txt"), fmt="mot15-2D", min_confidence=1)
    ts = mm.io.loadtxt(io.StringIO(_ours(mot15 / "det" / seq / "det.txt")), fmt="mot15-2D")
    acc = mm.utils.compare_to_groundtruth(gt, ts, "iou", distth=0.5)
    r = mm.metrics.create().compute(acc, metrics=["mota", "num_switches"], name=seq)
    assert float(r["mota"].iloc[0]) >= least_mota
    assert float(r["mota"].iloc[0]) < least_mota + 0.002
    assert int(r["num_switches"].iloc[0]) == switches
