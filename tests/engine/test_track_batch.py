"""Batched SORT over many flights equals the reference tracker run on each flight alone."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _synth_lot import SynthParams, synth_parking

from skyquery.engine.ops._common import flight_codes
from skyquery.engine.track import TrackParams, iou_matrix, track
from skyquery.engine.track.batch import overlap_pairs, sort_flights


def _groups(det: np.ndarray, tid: np.ndarray) -> list[tuple[int, ...]]:
    order = np.lexsort((det, tid))
    d, t = det[order], tid[order]
    return sorted(tuple(g.tolist()) for g in np.split(d, np.flatnonzero(np.diff(t)) + 1))


@pytest.mark.parametrize(
    "params",
    [TrackParams(), TrackParams(max_age=3, min_hits=1, iou_threshold=0.1)],
)
def test_sort_flights_equals_track_per_flight(params: TrackParams) -> None:
    """Noisy lot, 3 flights: every reported (track, detection) equals per-flight SORT."""
    p = SynthParams(n_flights=3, minutes=0.5, pairs=3, columns=30, jitter_m=0.4,
                    miss_rate=0.1, seed=3)  # fmt: skip
    d, _ = synth_parking(p)
    code, names = flight_codes(d.flight_id)
    assert names == ["synth-00", "synth-01", "synth-02"]
    xyxy = np.column_stack([d.xmin_m, d.ymin_m, d.xmax_m, d.ymax_m])
    det, tid = sort_flights(code, d.frame_idx, xyxy, params)
    ref_det, ref_id = [], []
    for c in range(3):
        rows = np.flatnonzero(code == c)
        tr = track(d.frame_idx[rows], xyxy[rows], params, first_frame=int(d.frame_idx[rows].min()))
        ref_det.append(rows[tr.det])
        ref_id.append(tr.ids + 100_000 * c)
    want = _groups(np.concatenate(ref_det), np.concatenate(ref_id))
    assert len(want) > 50
    assert _groups(det, tid) == want


def test_overlap_pairs_equal_the_dense_iou() -> None:
    """The sparse pairs are exactly the positive entries of the dense IoU, per code."""
    rng = np.random.default_rng(7)
    a = rng.random((60, 2)) * 30
    b = rng.random((50, 2)) * 30
    ab = np.column_stack([a, a + rng.random((60, 2)) * 4 + 0.5])
    bb = np.column_stack([b, b + rng.random((50, 2)) * 4 + 0.5])
    ac, bc = rng.integers(0, 2, 60), rng.integers(0, 2, 50)
    i, j, iou = overlap_pairs(ab, ac, bb, bc)
    dense = iou_matrix(ab, bb) * (ac[:, None] == bc[None, :])
    ii, jj = np.nonzero(dense > 0)
    got = sorted(zip(i.tolist(), j.tolist(), strict=True))
    assert got == sorted(zip(ii.tolist(), jj.tolist(), strict=True))
    assert np.allclose(iou, dense[i, j])


def test_synth_lot_counts() -> None:
    """The synthetic lot has the spots and frames its parameters say."""
    p = SynthParams(n_flights=2, minutes=1.0, pairs=2, columns=10, movers=0, miss_rate=0.0,
                    jitter_m=0.0, occupancy=1.0, turnover=0.0)  # fmt: skip
    d, f = synth_parking(p)
    assert len(f) == 2 * 300
    # Every spot is taken, so each flight sees the same cars again (stay = 0.7 of them).
    assert len(np.unique(d.extra["object_id"][d.flight_id == "synth-00"])) == 40
    assert p.bounds_m == (0.0, 0.0, 27.0, 36.0)
