"""Seeded landings closed through rendered pixels: the vehicle ends on the pad's true centre."""

from __future__ import annotations

import numpy as np
import pytest

from skyquery.arrays import Image
from skyquery.errors import ParamError
from skyquery.fleet.downcam import DownwardCamera
from skyquery.fleet.landing_sim import LandingRunParams, fly_landing
from skyquery.sim.world import World, WorldParams


@pytest.fixture(scope="module")
def downcam() -> DownwardCamera:
    """The simulator's world (seed 3) and the default downward camera."""
    return DownwardCamera(World(WorldParams(seed=3)))


class Occluded:
    """The downward camera, but the marker vanishes ``after_s`` into the landing."""

    def __init__(self, cam: DownwardCamera, after_s: float) -> None:
        self.cam, self.after_s = cam, after_s

    def frame(
        self, x_m: float, y_m: float, alt_m: float, yaw_rad: float, t_s: float = 0.0
    ) -> Image:
        if t_s < self.after_s:
            return self.cam.frame(x_m, y_m, alt_m, yaw_rad, t_s)
        i = self.cam.intrinsics
        return np.full((i.height_px, i.width_px, 3), 90, np.uint8)


@pytest.mark.parametrize("seed", [300, 301])
def test_precision_landing_on_the_pad(downcam: DownwardCamera, seed: int) -> None:
    """From 10 m, 2 m GPS error and gusts, it lands within 0.15 m of the pad's true centre,
    where a GPS-only landing of the same vehicle ends about its GPS error away (> 1.5 m)."""
    precise = fly_landing(downcam, seed, "precision")
    assert precise.landed
    assert precise.error_m < 0.15
    assert [n for n in precise.state_names if n != "landed"][-1] == "final"
    assert precise.fixes >= 0.75 * precise.frames  # all but the last metre's frames
    gps = fly_landing(downcam, seed, "gps")
    assert gps.landed and gps.frames == 0
    assert gps.error_m > 1.5
    # LAND holds where it began, which is one GPS error from the pad, plus gust drift.
    assert gps.error_m == pytest.approx(gps.gps_offset_m, abs=0.5)


def test_marker_lost_climbs_searches_then_lands_on_gps(downcam: DownwardCamera) -> None:
    """The marker vanishes 3 s in: hold, climb and search, then a GPS landing about the GPS
    error from the pad, on the ground and disarmed."""
    seed = 302
    res = fly_landing(downcam, seed, "precision", frames=Occluded(downcam, after_s=3.0))
    names = res.state_names
    assert res.landed
    assert "search" in names and names.index("search") < names.index("gps_fallback")
    assert [n for n in names if n != "landed"][-1] == "gps_fallback"
    # It lands where its GPS puts the pad: off by its GPS error then, give or take the gusts.
    assert res.error_m > 1.0
    assert res.error_m == pytest.approx(res.gps_error_end_m, abs=0.5)


def test_bad_method_and_run_params(downcam: DownwardCamera) -> None:
    """An unknown method and an out-of-range set-up are refused before anything flies."""
    with pytest.raises(ParamError, match=r"landing method among \['precision', 'gps'"):
        fly_landing(downcam, 0, "parachute")
    with pytest.raises(ParamError, match=r"start_alt_m must be in \[2.0, 100.0\], got 0.5"):
        LandingRunParams(start_alt_m=0.5)
