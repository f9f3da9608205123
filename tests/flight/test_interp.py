"""Interpolation at frame times and frame time generation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skyquery.errors import ParamError, TelemetryCoverageError
from skyquery.flight.interp import frame_times, interpolate
from skyquery.flight.model import Telemetry


def tel3() -> Telemetry:
    """Three samples 2 s apart, crossing north in yaw, with a NaN yaw at the end."""
    return Telemetry.from_columns(
        t=[100.0, 102.0, 104.0],
        lon=[8.0, 8.002, 8.004],
        lat=[50.0, 50.001, 50.001],
        alt_m=[10.0, 20.0, 40.0],
        yaw_deg=[359.0, 1.0, math.nan],
        extra={"gimbal_yaw_deg": [10.0, 350.0, 340.0], "speed_mps": [0.0, 4.0, 8.0]},
        source="hand.csv",
    )


def test_linear_columns_hand_computed() -> None:
    """Positions, altitude and extras are linear in time between neighbours."""
    out = interpolate(tel3(), [100.5, 103.0])
    np.testing.assert_allclose(out.lon, [8.0005, 8.003], rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.lat, [50.00025, 50.001], rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.alt_m, [12.5, 30.0])
    np.testing.assert_allclose(out.extra["speed_mps"], [1.0, 6.0])
    assert out.t.tolist() == [100.5, 103.0] and out.source == "hand.csv"


def test_yaw_takes_the_short_way_through_north() -> None:
    """359° to 1° passes 0° (quarter way: 359.5°, half: 0°, three quarters: 0.5°)."""
    out = interpolate(tel3(), [100.5, 101.0, 101.5])
    np.testing.assert_allclose(out.yaw_deg, [359.5, 0.0, 0.5], atol=1e-12)
    # extra columns named *yaw_deg are angles too: 10° to 350° passes 0° at the midpoint
    np.testing.assert_allclose(out.extra["gimbal_yaw_deg"], [5.0, 0.0, 355.0], atol=1e-12)


def test_nan_yaw_stays_nan() -> None:
    """Between a known and an unknown yaw the result is unknown."""
    out = interpolate(tel3(), [103.0, 104.0])
    assert math.isnan(float(out.yaw_deg[0])) and math.isnan(float(out.yaw_deg[1]))


def test_coverage_error_and_extrapolate_tolerance() -> None:
    """Outside the span raises; within extrapolate_s the end sample is used (clamped)."""
    with pytest.raises(
        TelemetryCoverageError,
        match=r"telemetry from hand\.csv covers 100\.000\.\.104\.000 s .*got a time 99\.500 s",
    ):
        interpolate(tel3(), [99.5, 101.0])
    out = interpolate(tel3(), [99.5, 104.4], extrapolate_s=0.5)
    assert out.alt_m.tolist() == [10.0, 40.0]
    assert out.lon.tolist() == [8.0, 8.004]
    with pytest.raises(TelemetryCoverageError, match=r"got a time 104\.600 s outside it"):
        interpolate(tel3(), [104.6], extrapolate_s=0.5)


def test_single_sample_and_empty_queries() -> None:
    """One sample answers queries within the tolerance; no queries give no rows."""
    one = tel3()[[1]]
    out = interpolate(one, [101.8, 102.0, 102.2], extrapolate_s=0.25)
    assert out.alt_m.tolist() == [20.0, 20.0, 20.0]
    assert len(interpolate(tel3(), [])) == 0


@pytest.mark.parametrize(
    ("t_s", "kw", "match"),
    [
        ([101.0, 101.0], {}, r"t_s must be strictly increasing"),
        ([math.nan], {}, r"t_s must hold finite times"),
        ([[101.0]], {}, r"t_s must be a 1-D array of times, got shape \(1, 1\)"),
        ([101.0], {"extrapolate_s": -1.0}, r"extrapolate_s must be a finite number >= 0, got -1"),
    ],
)
def test_bad_queries(t_s: object, kw: dict[str, float], match: str) -> None:
    """Malformed query times and tolerances are ParamErrors."""
    with pytest.raises(ParamError, match=match):
        interpolate(tel3(), t_s, **kw)  # type: ignore[arg-type]


def test_empty_telemetry_cannot_be_interpolated() -> None:
    """No samples is a coverage error naming the source."""
    with pytest.raises(TelemetryCoverageError, match=r"telemetry from x\.SRT has no samples"):
        interpolate(Telemetry.empty(source="x.SRT"), [0.0])


def test_frame_times_with_offset() -> None:
    """Frame k is at start_t + k/fps - offset_s on the telemetry clock."""
    np.testing.assert_allclose(frame_times(1000.0, 25.0, 4), [1000.0, 1000.04, 1000.08, 1000.12])
    np.testing.assert_allclose(frame_times(1000.0, 2.0, 3, offset_s=1.5), [998.5, 999.0, 999.5])
    assert frame_times(1000.0, 30.0, 0).tolist() == []
    # k / fps has no running-sum drift: frame 108000 of a 30 fps hour is exactly 3600 s in
    assert float(frame_times(0.0, 30.0, 108001)[-1]) == 3600.0


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((math.inf, 30.0, 1), r"start_t must be a finite Unix time"),
        ((0.0, 0.0, 1), r"fps must be a finite number > 0, got 0\.0"),
        ((0.0, 30.0, -1), r"n_frames must be an integer >= 0, got -1"),
        ((0.0, 30.0, 2.5), r"n_frames must be an integer >= 0, got 2\.5"),
    ],
)
def test_frame_times_bad_args(args: tuple[float, float, int], match: str) -> None:
    """Bad frame-time parameters are ParamErrors."""
    with pytest.raises(ParamError, match=match):
        frame_times(*args)


@st.composite
def telemetries(draw: st.DrawFn) -> Telemetry:
    """Random telemetry: increasing times, yaw in [0, 360) or NaN."""
    n = draw(st.integers(1, 12))
    steps = draw(st.lists(st.floats(0.01, 100.0), min_size=n, max_size=n))
    t = 1.6e9 + np.cumsum(steps)
    f = st.floats(-1e4, 1e4, allow_nan=False)
    yaw = st.one_of(st.just(math.nan), st.floats(0.0, 359.999))
    return Telemetry.from_columns(
        t=t,
        lon=draw(st.lists(st.floats(-180, 180), min_size=n, max_size=n)),
        lat=draw(st.lists(st.floats(-90, 90), min_size=n, max_size=n)),
        alt_m=draw(st.lists(f, min_size=n, max_size=n)),
        yaw_deg=draw(st.lists(yaw, min_size=n, max_size=n)),
        extra={"x": draw(st.lists(f, min_size=n, max_size=n))},
    )


@settings(max_examples=60, deadline=None, derandomize=True)
@given(telemetries())
def test_interpolating_at_sample_times_gives_the_samples(tel: Telemetry) -> None:
    """Property: interpolate(tel, tel.t) reproduces every column exactly, NaNs included."""
    out = interpolate(tel, tel.t)
    for name in ("t", "lon", "lat", "alt_m", "yaw_deg"):
        np.testing.assert_array_equal(getattr(out, name), getattr(tel, name))
    np.testing.assert_array_equal(out.extra["x"], tel.extra["x"])
