"""The aligners on a simulated out-and-back flight, against the simulator's true poses."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from skyquery.align import AlignParams, DirectGeoRef, FastAligner, GlobalGroups, frame_errors_m
from skyquery.align.types import TelemetryFix


def _run(aligner, fl, frames=None):  # type: ignore[no-untyped-def]
    idx = range(len(fl.t)) if frames is None else frames
    return [aligner.push(k, float(fl.t[k]), fl.images[k], fl.fixes[k]) for k in idx]


def _errors(fl, out, frames=None):  # type: ignore[no-untyped-def]
    idx = list(range(len(fl.t)) if frames is None else frames)
    H = np.stack([o.H_img_to_world for o in out])
    return frame_errors_m(fl.intr, H, [fl.truth[k] for k in idx])


def test_direct_georef_is_exact_with_perfect_telemetry(clean_flight) -> None:  # type: ignore[no-untyped-def]
    """With noise-free telemetry DirectGeoRef's grid error is zero (to 1 mm)."""
    e = _errors(clean_flight, _run(DirectGeoRef(clean_flight.intr), clean_flight))
    assert float(np.max(e)) < 1e-3


def test_direct_georef_is_metres_off_under_default_noise(noisy_flight) -> None:  # type: ignore[no-untyped-def]
    """Under the simulator's default GPS/compass noise DirectGeoRef is over 1 m off (median)."""
    e = _errors(noisy_flight, _run(DirectGeoRef(noisy_flight.intr), noisy_flight))
    assert float(np.median(e)) > 1.0


def test_fast_method_matches_truth_with_perfect_telemetry(clean_flight) -> None:  # type: ignore[no-untyped-def]
    """Image-based poses from exact telemetry stay within 0.15 m median, 1.5 m p90."""
    out = _run(FastAligner(clean_flight.intr, AlignParams(scale=1.0)), clean_flight)
    e = _errors(clean_flight, out)
    assert float(np.median(e)) < 0.15
    assert float(np.percentile(e, 90)) < 1.5
    assert sum(o.n_inliers > 0 for o in out) > 0.9 * len(out)


def test_return_leg_aligns_against_global_groups_of_the_outbound_leg(clean_flight) -> None:  # type: ignore[no-untyped-def]
    """Frames over ground seen on the way out are aligned to global groups ("ok")."""
    out = _run(FastAligner(clean_flight.intr, AlignParams(scale=1.0)), clean_flight)
    tail = out[-20:]  # back over the start of the route
    assert sum(o.reason == "ok" for o in tail) >= 15


def test_a_later_flight_reuses_the_stored_global_groups(clean_flight) -> None:  # type: ignore[no-untyped-def]
    """Global groups from one flight (round-tripped through columns) align the next at once."""
    first = FastAligner(clean_flight.intr, AlignParams(scale=1.0))
    _run(first, clean_flight, range(0, 40))
    first.close()
    groups = GlobalGroups.from_columns(first.groups.to_columns())
    assert len(groups) == len(first.groups) > 100
    second = FastAligner(clean_flight.intr, AlignParams(scale=1.0), groups)
    out = _run(second, clean_flight, range(0, 30))
    assert sum(o.reason == "ok" for o in out[5:]) >= 12
    assert float(np.median(_errors(clean_flight, out, range(0, 30)))) < 0.3


def _fresh(fl, n=12):  # type: ignore[no-untyped-def]
    a = FastAligner(fl.intr, AlignParams(scale=1.0))
    _run(a, fl, range(n))
    return a


def test_textureless_frame_falls_back_to_telemetry(clean_flight) -> None:  # type: ignore[no-untyped-def]
    """A blank frame (a flat roof) gets the telemetry pose, low quality and the reason."""
    a = _fresh(clean_flight)
    blank = np.full_like(clean_flight.images[12], 128)
    fp = a.push(12, float(clean_flight.t[12]), blank, clean_flight.fixes[12])
    assert "textureless frame" in fp.reason and fp.quality <= 0.1
    assert fp.pose is not None and fp.pose.x_m == pytest.approx(clean_flight.fixes[12].x_m)


def test_blurred_frame_falls_back_to_telemetry(clean_flight) -> None:  # type: ignore[no-untyped-def]
    """A heavily blurred frame is reported as blurred and keeps the telemetry pose."""
    a = _fresh(clean_flight)
    a._since_key = a.params.key_max_interval  # force a key frame on the blurred one
    img = cv2.GaussianBlur(clean_flight.images[12], (0, 0), 8)
    fp = a.push(12, float(clean_flight.t[12]), img, clean_flight.fixes[12])
    assert "blurred frame" in fp.reason or "few keypoints" in fp.reason
    assert fp.quality <= 0.1


def test_gps_jump_is_ignored_when_images_align(clean_flight) -> None:  # type: ignore[no-untyped-def]
    """A 150 m GPS jump is reported but the image-based pose stays within 0.5 m."""
    a = _fresh(clean_flight)
    f = clean_flight.fixes[12]
    bad = TelemetryFix(f.t, f.x_m + 150.0, f.y_m, f.h_m, f.yaw_rad, f.gap_s)
    fp = a.push(12, f.t, clean_flight.images[12], bad)
    e = _errors(clean_flight, [fp], [12])
    assert "GPS jump" in fp.reason and fp.quality < 1.0
    assert float(e[0]) < 0.5


def test_telemetry_gap_is_reported(clean_flight) -> None:  # type: ignore[no-untyped-def]
    """A frame inside a 5 s telemetry gap keeps an image pose and names the gap."""
    a = _fresh(clean_flight)
    f = clean_flight.fixes[12]
    fp = a.push(
        12,
        f.t,
        clean_flight.images[12],
        TelemetryFix(f.t, f.x_m, f.y_m, f.h_m, f.yaw_rad, gap_s=5.0),
    )
    assert "telemetry gap of 5.0 s" in fp.reason
    assert float(_errors(clean_flight, [fp], [12])[0]) < 0.5


def test_missing_heading_is_recovered_from_the_images(clean_flight) -> None:  # type: ignore[no-untyped-def]
    """Without a compass reading the frame's yaw still comes out within 1 degree."""
    a = _fresh(clean_flight)
    f = clean_flight.fixes[12]
    fp = a.push(
        12, f.t, clean_flight.images[12], TelemetryFix(f.t, f.x_m, f.y_m, f.h_m, math.nan, f.gap_s)
    )
    assert "missing heading" in fp.reason and fp.pose is not None
    d = math.remainder(fp.pose.yaw_rad - clean_flight.truth[12].yaw_rad, 2 * math.pi)
    assert abs(math.degrees(d)) < 1.0


def test_dropped_frames_restart_tracking(clean_flight) -> None:  # type: ignore[no-untyped-def]
    """Skipping 20 frames (4 s) restarts tracking, says so, and still gives a pose."""
    a = _fresh(clean_flight)
    fp = a.push(32, float(clean_flight.t[32]), clean_flight.images[32], clean_flight.fixes[32])
    assert "dropped frames (4.2 s); tracking restarted" in fp.reason
    assert fp.pose is not None
    assert float(_errors(clean_flight, [fp], [32])[0]) < 0.5
