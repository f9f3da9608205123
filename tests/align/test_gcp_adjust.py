"""The key-frame bundle adjustment of a video flight to its GCPs, against the simulator's truth."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from skyquery.align import AlignParams, FastAligner, frame_errors_m
from skyquery.align.gcp_adjust import GcpAdjustParams, KeyFrames, _blocks, adjust_to_gcps
from skyquery.align.gcp_file import GcpList
from skyquery.align.reference_gcp import VideoGcps, gcp_residuals
from skyquery.errors import ParamError
from skyquery.sim import World, WorldParams
from skyquery.sim.gcp import observe_gcps, place_gcps

#: Three key frames a second at the flight's 5 fps: every 2nd frame (0.4 s).
KEY_S = 0.4


@pytest.fixture(scope="module")
def flight(flight_factory) -> Any:  # type: ignore[no-untyped-def]
    """20 s at 5 fps, 480 x 270, the simulator's default telemetry noise (seed 11)."""
    return flight_factory(noise=True, seconds=20.0, seed=11)  # type: ignore[no-any-return]


@pytest.fixture(scope="module")
def region() -> Any:
    return World(WorldParams(seed=1)).region


def _gcps(fl: Any, moved: dict[str, float] | None = None) -> GcpList:
    """5 GCPs marked with 0.25 px of noise (1 px at 1080p) in every frame that shows them."""
    pts = place_gcps(fl.truth, fl.intr, 5, seed=5)
    rows = observe_gcps(
        pts, [f"gcp{k + 1}" for k in range(5)], fl.truth,
        [("video.mp4", k) for k in range(len(fl.truth))], fl.intr, 0.25, seed=6,
    )  # fmt: skip
    moved = moved or {}
    return GcpList("local", tuple(replace(g, x_m=g.x_m + moved.get(g.label, 0.0)) for g in rows))


@pytest.fixture(scope="module")
def forward(flight: Any) -> tuple[list[Any], KeyFrames]:
    """The fast method without GCPs, keeping key frames."""
    a = FastAligner(flight.intr, AlignParams(scale=1.0))
    keys = KeyFrames(KEY_S, 1.0)
    out = []
    for k, (im, fx) in enumerate(zip(flight.images, flight.fixes, strict=True)):
        f = a.push(k, float(flight.t[k]), im, fx)
        keys.offer(f, im)
        out.append(f)
    a.close()
    return out, keys


def _err(fl: Any, frames: list[Any]) -> np.ndarray:
    return frame_errors_m(fl.intr, np.stack([f.H_img_to_world for f in frames]), fl.truth)


def _params(**kw: Any) -> GcpAdjustParams:
    return GcpAdjustParams(key_every_s=KEY_S, **kw)


def test_adjusting_to_5_gcps_brings_a_first_flight_to_decimetres(
    flight: Any, forward: tuple[list[Any], KeyFrames], region: Any
) -> None:
    """GPS-limited (>0.8 m) before; under 0.2 m after, and better than the online anchor."""
    out, keys = forward
    gl = _gcps(flight)
    res = adjust_to_gcps(out, keys, flight.intr, VideoGcps.from_gcp_list(gl), region, _params())
    err0, err = _err(flight, out), _err(flight, res.frames)
    assert float(np.median(err0)) > 0.8
    assert float(np.median(err)) < 0.2
    # The online anchor moves each frame onto its points one by one: worse here.
    a = FastAligner(flight.intr, AlignParams(scale=1.0), None, None, VideoGcps.from_gcp_list(gl))
    online = [a.push(k, float(flight.t[k]), im, fx) for k, (im, fx) in
              enumerate(zip(flight.images, flight.fixes, strict=True))]  # fmt: skip
    assert float(np.median(err)) < 0.7 * float(np.median(_err(flight, online)))
    assert len(keys) == 50 and res.n_keys == res.n_adjusted == 50 and res.n_blocks == 1
    assert res.n_control > 10 and res.n_landmarks > 100
    # Frame indices, times, methods and reasons are the forward pass's.
    assert [(f.frame_idx, f.t, f.reason) for f in res.frames] == [
        (f.frame_idx, f.t, f.reason) for f in out
    ]
    resid = gcp_residuals(res.frames, flight.intr, gl)
    assert {r.label for r in resid} == {f"gcp{k}" for k in range(1, 6)}
    assert all(r.mean_m < 0.3 and not r.flagged for r in resid)


def test_a_long_flight_in_blocks_is_adjusted_as_well_as_in_one(
    flight: Any, forward: tuple[list[Any], KeyFrames], region: Any
) -> None:
    """Blocks of 16 key frames sharing 4: every key frame adjusted, decimetres still."""
    out, keys = forward
    vg = VideoGcps.from_gcp_list(_gcps(flight))
    res = adjust_to_gcps(out, keys, flight.intr, vg, region, _params(max_keys=16, block_overlap=4))
    assert res.n_blocks == 4 and res.n_adjusted == 50
    assert float(np.median(_err(flight, res.frames))) < 0.25


def test_one_point_alone_does_not_turn_the_flight_about_it(
    flight: Any, forward: tuple[list[Any], KeyFrames], region: Any
) -> None:
    """Only gcp2, in 5 key frames at the end: one point fixes no heading, so nothing is
    adjusted. (Solved on it, in blocks of 16 the flight turned about it to a 2.20 m median
    against the fast poses' 1.86 m; in one block of 50 it reached 0.75 m.)"""
    out, keys = forward
    gl = _gcps(flight)
    late = GcpList("local", tuple(g for g in gl.gcps if (g.frame or 0) >= 70))
    seen = {g.label for g in late.gcps if g.frame in set(keys.frame_idx)}
    assert seen == {"gcp2"}
    vg = VideoGcps.from_gcp_list(late)
    res = adjust_to_gcps(out, keys, flight.intr, vg, region, _params())
    assert res.n_adjusted == 0 and res.n_blocks == 0 and res.n_control == 5
    assert [f.pose for f in res.frames] == [f.pose for f in out]
    # With two points (from frame 50 on: gcp2 and gcp4) the whole flight is adjusted.
    two = GcpList("local", tuple(g for g in gl.gcps if (g.frame or 0) >= 50))
    res = adjust_to_gcps(out, keys, flight.intr, VideoGcps.from_gcp_list(two), region, _params())
    assert res.n_adjusted == 50
    assert float(np.median(_err(flight, res.frames))) < 0.1


def test_without_control_points_in_key_frames_the_poses_stay(
    flight: Any, forward: tuple[list[Any], KeyFrames], region: Any
) -> None:
    """GCPs only on frames that are not key frames: nothing adjusted, every pose unchanged."""
    out, keys = forward
    gl = _gcps(flight)
    odd = GcpList("local", tuple(g for g in gl.gcps if (g.frame or 0) % 2 == 1))
    res = adjust_to_gcps(out, keys, flight.intr, VideoGcps.from_gcp_list(odd), region, _params())
    assert res.n_adjusted == 0 and res.n_blocks == 0 and res.n_control == 0
    for f, f0 in zip(res.frames, out, strict=True):
        assert f.pose == f0.pose


def test_a_gcp_surveyed_10_m_off_is_flagged_after_the_adjustment(
    flight: Any, forward: tuple[list[Any], KeyFrames], region: Any
) -> None:
    """The robust solve keeps to the four good points; the bad one's residual stands out."""
    out, keys = forward
    gl = _gcps(flight, moved={"gcp3": 10.0})
    res = adjust_to_gcps(out, keys, flight.intr, VideoGcps.from_gcp_list(gl), region, _params())
    resid = {r.label: r for r in gcp_residuals(res.frames, flight.intr, gl)}
    assert resid["gcp3"].flagged and resid["gcp3"].mean_m > 5.0
    assert not any(r.flagged for k, r in resid.items() if k != "gcp3")


def test_key_frames_are_kept_by_time_not_by_count(flight: Any, forward: Any) -> None:
    """At 5 fps and 0.4 s: frames 0, 2, 4, ...; a frame without a pose is never kept."""
    _, keys = forward
    assert keys.frame_idx == list(range(0, 100, 2))
    assert keys.images[0].shape == (270, 480) and keys.images[0].dtype == np.uint8
    k = KeyFrames(0.4, 0.5)
    f = forward[0][0]
    k.offer(replace(f, pose=None), flight.images[0])
    k.offer(f, None)
    assert len(k) == 0
    k.offer(f, flight.images[0])
    assert len(k) == 1 and k.images[0].shape == (135, 240)


def test_blocks_cover_the_key_frames_with_the_stated_overlap() -> None:
    """Hand-computed: 10 keys in blocks of 4 sharing 1; a short flight is one block."""
    assert _blocks(10, 4, 1) == [(0, 4), (3, 7), (6, 10)]
    assert _blocks(3, 4, 1) == [(0, 3)]
    assert _blocks(0, 4, 1) == []


@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        ({"key_every_s": 0.0}, r"key_every_s must be a finite number > 0, got 0.0"),
        ({"max_keys": 10, "block_overlap": 5}, r"block_overlap must be in \[0, max_keys / 2\)"),
        ({"min_control": 0}, r"min_control must be an integer >= 1, got 0"),
        ({"min_points": 0}, r"min_points must be an integer >= 1, got 0"),
        ({"hold_s": -1.0}, r"hold_s must be >= 0, got -1.0"),
    ],
)
def test_bad_settings_are_refused_in_one_line(kw: dict[str, Any], msg: str) -> None:
    with pytest.raises(ParamError, match=msg):
        GcpAdjustParams(**kw)
