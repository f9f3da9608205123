"""bench/_apps_score.py: sighting runs and the one-to-one event F1, on hand-made cases."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely

from skyquery.engine.dataframes import Detections, Sequences

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import _apps_score as apps

# One detection: (flight, t, object id, x, y).
Row = tuple[str, float, int, float, float]


def _dets(rows: list[Row]) -> Detections:
    """Unit boxes centred on (x, y), with ``extra['object_id']`` (an empty table too)."""
    fl = np.asarray([r[0] for r in rows], dtype=object)
    return Detections.from_columns(
        flight_id=fl, frame_idx=np.arange(len(rows)), t=np.asarray([r[1] for r in rows], float),
        x_m=np.asarray([r[3] for r in rows], float), y_m=np.asarray([r[4] for r in rows], float),
        length_m=1.0, width_m=1.0, extra={"object_id": np.asarray([r[2] for r in rows], np.int64)},
    )  # fmt: skip


def _seqs(tracks: list[list[Row]]) -> Sequences:
    """One sequence per list of detections, ids 0, 1, ... in order."""
    rows = [r for tr in tracks for r in tr]
    members, k = [], 0
    for tr in tracks:
        members.append(list(range(k, k + len(tr))))
        k += len(tr)
    return Sequences.from_lists(list(range(len(tracks))), members, _dets(rows))


def _track(flight: str, oid: int, ts: list[float], x: float = 0.0, y: float = 0.0) -> list[Row]:
    return [(flight, t, oid, x, y) for t in ts]


def _runs(s: Any) -> list[tuple[int, str, float, float, int, int]]:
    """The runs as (event, flight, t0, t1, n, n_on) tuples, in the order returned."""
    return [
        (int(e), str(f), float(a), float(b), int(n), int(o))
        for e, f, a, b, n, o in zip(s.event, s.flight, s.t0, s.t1, s.n, s.n_on, strict=True)
    ]


# ------------------------------------------------------------------ sighting_runs


def test_one_event_seen_in_one_run() -> None:
    """Event 0 is object 5 over [10, 20]; flight a sees it at 12, 12.5, 13, 13.5, 14.

    The sightings at 9 and 25 are outside the event, object 6 has no event: one run,
    12 to 14, 5 sightings; with ``on`` = "x > 0" (x = -1 at 12 and 12.5), 3 of them on.
    """
    truth = _dets(
        [("a", 9.0, 5, 1.0, 0.0)]
        + [("a", t, 5, -1.0 if t < 13 else 1.0, 0.0) for t in (12.0, 12.5, 13.0, 13.5, 14.0)]
        + [("a", 25.0, 5, 1.0, 0.0), ("a", 12.0, 6, 1.0, 0.0)]
    )
    oid, t0, t1 = np.array([5]), np.array([10.0]), np.array([20.0])
    s = apps.sighting_runs(truth, oid, t0, t1)
    assert len(s) == 1
    assert _runs(s) == [(0, "a", 12.0, 14.0, 5, 5)]
    s = apps.sighting_runs(truth, oid, t0, t1, on=lambda ev, x, y: x > 0)
    assert _runs(s) == [(0, "a", 12.0, 14.0, 5, 3)]


def test_a_gap_splits_an_event_into_two_runs() -> None:
    """Object 5 over [10, 50], seen at 12, 12.5, 13 and, after a 2 s gap, at 15, 15.5.

    A gap above ``gap_s`` (1 s) starts a new run: (12..13, n 3) and (15..15.5, n 2). A gap
    of exactly 1 s is bridged (17, 18: one run). With ``gap_s`` = 2 the first gap is
    bridged too, and the 15.5 -> 17 gap (1.5 s): one run 12..18 of 7. Flight b seeing the
    object at the same times is a run of its own.
    """
    ts = [12.0, 12.5, 13.0, 15.0, 15.5, 17.0, 18.0]
    truth = _dets([("a", t, 5, 0.0, 0.0) for t in ts] + [("b", 12.0, 5, 0.0, 0.0)])
    oid, t0, t1 = np.array([5]), np.array([10.0]), np.array([50.0])
    assert _runs(apps.sighting_runs(truth, oid, t0, t1)) == [
        (0, "a", 12.0, 13.0, 3, 3),
        (0, "a", 15.0, 15.5, 2, 2),
        (0, "a", 17.0, 18.0, 2, 2),
        (0, "b", 12.0, 12.0, 1, 1),
    ]
    assert _runs(apps.sighting_runs(truth, oid, t0, t1, gap_s=2.0)) == [
        (0, "a", 12.0, 18.0, 7, 7),
        (0, "b", 12.0, 12.0, 1, 1),
    ]


def test_runs_index_the_event_table_as_given() -> None:
    """Events (object 9, [0, 5]) and (object 5, [0, 5]), not sorted by object: the runs
    name events 0 and 1 in that order; object 9 at t = 6 is after its event.
    """
    truth = _dets([("a", 1.0, 5, 0, 0), ("a", 2.0, 9, 0, 0), ("a", 6.0, 9, 0, 0)])
    s = apps.sighting_runs(truth, np.array([9, 5]), np.array([0.0, 0.0]), np.array([5.0, 5.0]))
    assert _runs(s) == [(0, "a", 2.0, 2.0, 1, 1), (1, "a", 1.0, 1.0, 1, 1)]


def test_sighting_runs_of_empty_inputs() -> None:
    """No events, no sightings, or no sighting inside an event: no runs."""
    truth = _dets([("a", 1.0, 5, 0.0, 0.0)])
    none = np.zeros(0)
    assert len(apps.sighting_runs(truth, np.zeros(0, np.int64), none, none)) == 0
    assert len(apps.sighting_runs(_dets([]), np.array([5]), np.array([0.0]), np.array([9.0]))) == 0
    assert len(apps.sighting_runs(truth, np.array([5]), np.array([2.0]), np.array([9.0]))) == 0


# ------------------------------------------------------------------ score_events

# Sequences of flight a: q0 and q1 follow object 5 at the origin over 11..19 s and 41..49 s
# (one event, seen on two passes), q2 is a false sighting (object -1, at (50, 50)).
Q0 = _track("a", 5, [11.0, 15.0, 19.0])
Q1 = _track("a", 5, [41.0, 45.0, 49.0])
Q2 = _track("a", -1, [15.0], 50.0, 50.0)
ORIGIN, FAR = shapely.Point(0, 0), shapely.Point(100, 0)


def test_per_sighting_score_of_a_split_event_a_false_sighting_and_a_miss() -> None:
    """Sightings: object 5 on flight a over [10, 20] and [40, 50], object 7 over [10, 20].

    q0 matches the first sighting, q1 the second (same object, same flight, overlapping;
    q0 does not overlap [40, 50]), q2 matches nothing, object 7 is missed. tp = 2 of 3
    sequences and 3 sightings: P = R = F1 = 2/3, and the lenient reading the same.
    """
    seqs = _seqs([Q0, Q1, Q2])
    sc = apps.score_events(
        seqs, np.array([5, 5, 7]), [ORIGIN, ORIGIN, FAR], np.array([10.0, 40.0, 10.0]),
        np.array([20.0, 50.0, 20.0]), flight=np.array(["a", "a", "a"], dtype=object),
    )  # fmt: skip
    assert (sc["predicted"], sc["events"], sc["tp"]) == (3, 3, 2)
    for k in ("precision", "recall", "f1", "lenient_precision", "lenient_recall", "lenient_f1"):
        assert sc[k] == pytest.approx(2 / 3, abs=1e-12), k


def test_per_event_score_counts_the_two_passes_once() -> None:
    """Events: object 5 over [10, 50] and object 7 (missed); the same three sequences.

    q0 and q1 may both match event 0, one-to-one only one does: tp = 1, P = 1/3, R = 1/2,
    F1 = 2 (1/3)(1/2) / (5/6) = 2/5. Lenient: q0 and q1 right (2/3), event 0 hit (1/2),
    F1 = 2 (2/3)(1/2) / (7/6) = 4/7.
    """
    seqs = _seqs([Q0, Q1, Q2])
    sc = apps.score_events(seqs, np.array([5, 7]), [ORIGIN, FAR], np.array([10.0, 10.0]),
                           np.array([50.0, 20.0]))  # fmt: skip
    assert (sc["predicted"], sc["events"], sc["tp"]) == (3, 2, 1)
    assert sc["precision"] == pytest.approx(1 / 3, abs=1e-12)
    assert sc["recall"] == pytest.approx(1 / 2, abs=1e-12)
    assert sc["f1"] == pytest.approx(2 / 5, abs=1e-12)
    assert sc["lenient_precision"] == pytest.approx(2 / 3, abs=1e-12)
    assert sc["lenient_recall"] == pytest.approx(1 / 2, abs=1e-12)
    assert sc["lenient_f1"] == pytest.approx(4 / 7, abs=1e-12)


def test_a_sequence_of_another_object_matches_when_near_in_space_and_time() -> None:
    """One sighting: object 5, flight a, [10, 20], at the origin. Sequences of object 8:

    qa at 2.9 m during the run (matches: within 3 m), qb at 3.1 m, qc at 1 m on flight b,
    qd at 1 m at 30..32 s (after the run). tp = 1 of 4: P = 1/4, R = 1, F1 = 2/5.
    """
    seqs = _seqs([
        _track("a", 8, [12.0, 14.0], 2.9), _track("a", 8, [12.0, 14.0], 3.1),
        _track("b", 8, [12.0, 14.0], 1.0), _track("a", 8, [30.0, 32.0], 1.0),
    ])  # fmt: skip
    sc = apps.score_events(seqs, np.array([5]), [ORIGIN], np.array([10.0]), np.array([20.0]),
                           flight=np.array(["a"], dtype=object))  # fmt: skip
    assert sc["tp"] == 1
    assert sc["lenient_precision"] == pytest.approx(1 / 4, abs=1e-12)
    assert (sc["precision"], sc["recall"]) == pytest.approx((1 / 4, 1.0), abs=1e-12)
    assert sc["f1"] == pytest.approx(2 / 5, abs=1e-12)


def test_majority_object_picks_the_most_frequent_true_id() -> None:
    """Detections of objects 4, 4, 3 give 4; of -1, -1, 3 give 3 (false positives never win)."""
    seqs = _seqs([
        [("a", 1.0, 4, 0, 0), ("a", 2.0, 4, 0, 0), ("a", 3.0, 3, 0, 0)],
        [("a", 1.0, -1, 0, 0), ("a", 2.0, -1, 0, 0), ("a", 3.0, 3, 0, 0)],
    ])  # fmt: skip
    assert apps.majority_object(seqs).tolist() == [4, 3]


def test_score_events_of_empty_inputs() -> None:
    """No sequences (also over a pool without ``object_id``): tp 0, P = R = F1 = 0 with two
    events. No events: one sequence, P = 0 / 1 = 0, R undefined (0), F1 0.
    """
    ev = (np.array([5, 7]), [ORIGIN, FAR], np.array([10.0, 10.0]), np.array([20.0, 20.0]))
    for seqs in (_seqs([]), Sequences.empty()):
        sc = apps.score_events(seqs, *ev)
        assert (sc["predicted"], sc["events"], sc["tp"]) == (0, 2, 0)
        assert (sc["precision"], sc["recall"], sc["f1"], sc["lenient_f1"]) == (0, 0, 0, 0)
    sc = apps.score_events(_seqs([Q2]), np.zeros(0, np.int64), [], np.zeros(0), np.zeros(0))
    assert (sc["predicted"], sc["events"], sc["tp"]) == (1, 0, 0)
    assert (sc["precision"], sc["recall"], sc["f1"], sc["lenient_f1"]) == (0, 0, 0, 0)


def test_score_both_from_sighting_runs() -> None:
    """Truth -> runs -> both scores, as the bench does for hazards (a run counts above 5 s).

    Object 5 over [0, 60] is seen 10..18 and 40..48 (1 s steps, a 22 s gap): two runs of
    8 s. Object 7 over [0, 60] is seen 10..14 (1 s steps): 4 s, not counted. Sequences
    (object 5, 10..18) and q2 (false): per sighting tp 1 of 2 sequences and 2 sightings,
    P = R = F1 = 1/2; per event (one event with a counted run) tp 1, P = 1/2, R = 1,
    F1 = 2/3.
    """
    truth = _dets(
        [("a", t, 5, 0.0, 0.0) for t in [*range(10, 19), *range(40, 49)]]
        + [("a", t, 7, 100.0, 0.0) for t in range(10, 15)]
    )
    oid, t0, t1 = np.array([5, 7]), np.array([0.0, 0.0]), np.array([60.0, 60.0])
    runs = apps.sighting_runs(truth, oid, t0, t1)
    assert [(e, a, b) for e, _, a, b, _, _ in _runs(runs)] == [
        (0, 10.0, 18.0), (0, 40.0, 48.0), (1, 10.0, 14.0),
    ]  # fmt: skip
    seqs = _seqs([_track("a", 5, [10.0, 14.0, 18.0]), Q2])
    per_sighting, per_event = apps.score_both(
        seqs, runs, runs.t1 - runs.t0 > 5.0, oid, [ORIGIN, FAR], t0, t1
    )
    assert (per_sighting["events"], per_sighting["tp"]) == (2, 1)
    assert per_sighting["f1"] == pytest.approx(1 / 2, abs=1e-12)
    assert (per_event["events"], per_event["tp"]) == (1, 1)
    assert (per_event["precision"], per_event["recall"]) == pytest.approx((1 / 2, 1.0))
    assert per_event["f1"] == pytest.approx(2 / 3, abs=1e-12)


def test_majority_object_without_true_ids_is_minus_one() -> None:
    """A trained detector's detections carry no ``object_id``: no sequence has a true
    object, so only the near-in-space-and-time rule can match it."""
    rows = [("a", 1.0, 0, 0.0, 0.0), ("a", 2.0, 0, 0.0, 0.0)]
    d = _dets(rows)
    plain = Detections.from_columns(
        flight_id=d.flight_id, frame_idx=d.frame_idx, t=d.t, x_m=d.x_m, y_m=d.y_m,
        length_m=1.0, width_m=1.0,
    )  # fmt: skip
    seqs = Sequences.from_lists([0], [[0, 1]], plain)
    assert apps.majority_object(seqs).tolist() == [-1]
    sc = apps.score_events(seqs, np.array([0]), [ORIGIN], np.array([0.0]), np.array([5.0]))
    assert sc["tp"] == 1  # by position: both detections at the origin during [0, 5]


# ------------------------------------------------------------------ speed_ratio


def _entry(method: str, f1s: tuple[float, float, float], align_s: float) -> dict[str, Any]:
    return {"method": method, "first": {"f1": dict(zip(apps.APPS, f1s, strict=True)),
                                        "align_s_per_frame": align_s}}  # fmt: skip


def test_speed_ratio_at_the_same_f1() -> None:
    """Fast: mean F1 0.6 at 10 ms (scale a) and 0.8 at 20 ms (scale b): its best is b.
    OrthoimageSIFT: 0.7 at 50 ms, 0.79 at 300 ms, 0.9 at 900 ms: the cheapest within 0.02
    of 0.8 is 300 ms (0.79), ratio 300 / 20 = 15."""
    chain = {
        "fa": _entry("fast", (0.6, 0.6, 0.6), 0.010), "fb": _entry("fast", (0.7, 0.8, 0.9), 0.020),
        "o1": _entry("ortho-sift", (0.7, 0.7, 0.7), 0.050),
        "o2": _entry("ortho-sift", (0.79, 0.79, 0.79), 0.300),
        "o3": _entry("ortho-sift", (0.9, 0.9, 0.9), 0.900),
        "d": _entry("direct", (0.1, 0.1, 0.1), 0.001),
    }  # fmt: skip
    sr = apps.speed_ratio(chain)
    assert sr["reached"] is True
    assert (sr["fast"]["config"], sr["ortho_sift"]["config"]) == ("fb", "o2")
    assert sr["ratio"] == pytest.approx(15.0, rel=1e-12)


def test_speed_ratio_when_ortho_sift_never_reaches_the_fast_f1() -> None:
    """OrthoimageSIFT tops out at 0.5 (40 ms) and 0.4 (80 ms) below the fast 0.8 (20 ms):
    not reached; the ratio is against its most accurate point, 40 / 20 = 2."""
    chain = {
        "f": _entry("fast", (0.8, 0.8, 0.8), 0.020),
        "o1": _entry("ortho-sift", (0.5, 0.5, 0.5), 0.040),
        "o2": _entry("ortho-sift", (0.4, 0.4, 0.4), 0.080),
    }
    sr = apps.speed_ratio(chain)
    assert sr["reached"] is False
    assert sr["ortho_sift"]["config"] == "o1"
    assert sr["ratio"] == pytest.approx(2.0, rel=1e-12)
    assert apps.speed_ratio({"f": chain["f"]})["ratio"] == 0.0  # no ortho-sift point
