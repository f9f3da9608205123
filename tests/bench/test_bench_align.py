"""bench/_align.py's GPS floor: the approximate and the exact floor on hand values and limits.

Both floors are ``sigma * RADIAL_MEDIAN * sqrt(var / sigma^2)`` with sigma = 1.5 m, tau =
120 s and RADIAL_MEDIAN = sqrt(2 ln 2) = 1.17741, so the cap (one GPS draw, var = sigma^2)
is 1.5 * 1.17741 = 1.76612 m.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
CAP = 1.5 * math.sqrt(2.0 * math.log(2.0))  # 1.76612 m


def _load() -> ModuleType:
    """bench/_align.py as a module (it puts bench/ on sys.path for its helpers)."""
    spec = importlib.util.spec_from_file_location("_bench_align", ROOT / "bench" / "_align.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("_bench_align", mod)
    spec.loader.exec_module(mod)
    return mod


align = _load()


def test_constants_are_the_documented_ones() -> None:
    """sigma 1.5 m, tau 120 s, and the radial median factor sqrt(2 ln 2) = 1.1774 (the 1.18)."""
    assert align.GPS_SIGMA_M == 1.5
    assert align.GPS_TAU_S == 120.0
    rm = align.RADIAL_MEDIAN
    assert abs(rm - 1.1774100225) < 1e-9
    assert abs(rm - 1.18) < 0.003


def test_gps_floor_on_hand_values() -> None:
    """``1.5 * sqrt(2 tau / T) * 1.1774``, capped at one draw.

    T = 960 s: sqrt(240 / 960) = 0.5, floor 0.88306 m. T = 240 s: sqrt(1) = 1, the cap
    1.76612 m. T = 60 s and T <= 0: the cap (the square root would be above 1).
    """
    assert align.gps_floor_m(960.0) == pytest.approx(0.8830575169, abs=1e-9)
    assert align.gps_floor_m(240.0) == pytest.approx(CAP, abs=1e-12)
    assert align.gps_floor_m(60.0) == pytest.approx(CAP, abs=1e-12)
    assert align.gps_floor_m(0.0) == pytest.approx(CAP, abs=1e-12)
    assert align.gps_floor_m(-5.0) == pytest.approx(CAP, abs=1e-12)
    # The rounded factor 1.18 gives the same to 0.3 %.
    assert align.gps_floor_m(960.0) == pytest.approx(1.5 * math.sqrt(240 / 960) * 1.18, rel=3e-3)


@pytest.mark.parametrize("seconds", [240.0, 600.0, 1200.0, 9600.0])
def test_doubling_the_flight_time_divides_the_floor_by_sqrt2(seconds: float) -> None:
    """floor(T) / floor(2T) = sqrt(2) once T is past the cap (T >= 2 tau = 240 s)."""
    ratio = align.gps_floor_m(seconds) / align.gps_floor_m(2.0 * seconds)
    assert ratio == pytest.approx(math.sqrt(2.0), rel=1e-12)


def test_exact_floor_of_one_flight_is_the_closed_form() -> None:
    """One flight: the map's variance is v(T), ``sigma^2 (2r)(1 - r(1 - e^(-1/r)))``, r = tau/T.

    T = 1200 s, r = 0.1: v / sigma^2 = 0.2 (0.9 + 0.1 e^-10) = 0.1800009, floor
    1.76612 * sqrt(0.1800009) = 0.749301 m, below the approximate 0.789831 m (the
    approximation drops the ``1 - r`` factor). T = 600 s, r = 0.2: 0.4 (0.8 + 0.2 e^-5) =
    0.3205390, floor 0.999907 m.
    """
    assert align.gps_floor_exact_m([1200.0]) == pytest.approx(0.7493010399, abs=1e-9)
    assert align.gps_floor_m(1200.0) == pytest.approx(0.7898306543, abs=1e-9)
    assert align.gps_floor_exact_m([600.0]) == pytest.approx(0.9999066357, abs=1e-9)
    for T in (30.0, 240.0, 1800.0, 7200.0):
        r = 120.0 / T
        closed = CAP * math.sqrt(2 * r * (1 - r * (1 - math.exp(-T / 120.0))))
        assert align.gps_floor_exact_m([T]) == pytest.approx(closed, rel=1e-12)


def test_exact_floor_limits() -> None:
    """No flight: the cap. T << tau: the cap (v -> sigma^2; T = 1 s: v = 0.99723 sigma^2,
    floor 1.763665 m). T >> tau: the approximate floor (ratio sqrt(1 - r) to first order,
    1 - 6e-5 at T = 10^6 s).
    """
    assert align.gps_floor_exact_m([]) == pytest.approx(CAP, abs=1e-12)
    assert align.gps_floor_exact_m([1.0]) == pytest.approx(1.7636654993, abs=1e-9)
    long = 1.0e6
    assert align.gps_floor_exact_m([long]) / align.gps_floor_m(long) == pytest.approx(
        math.sqrt(1 - 120.0 / long), rel=1e-9
    )


def test_exact_floor_over_several_flights() -> None:
    """Flights weigh by their time flown: var = sum(T_i^2 v(T_i)) / (sum T_i)^2.

    K equal flights: v(T) / K, so the floor divides by sqrt(K). Flights of 600 and 1800 s:
    v(600) = 0.3205390, v(1800) = (2/15)(14/15 + e^-15 / 15) = 0.1244444; var =
    (600^2 * 0.3205390 + 1800^2 * 0.1244444) / 2400^2 = 0.0900337, floor 0.529934 m. Two
    long flights of T give about one flight of 2T (to 1e-3 at T = 10^5 s).
    """
    one = align.gps_floor_exact_m([1200.0])
    assert align.gps_floor_exact_m([1200.0] * 2) == pytest.approx(one / math.sqrt(2), rel=1e-12)
    assert align.gps_floor_exact_m([1200.0] * 16) == pytest.approx(one / 4, rel=1e-12)
    assert align.gps_floor_exact_m([600.0, 1800.0]) == pytest.approx(0.5299336719, abs=1e-9)
    assert align.gps_floor_exact_m([1800.0, 600.0]) == pytest.approx(0.5299336719, abs=1e-9)
    T = 1.0e5
    assert align.gps_floor_exact_m([T, T]) == pytest.approx(
        align.gps_floor_exact_m([2 * T]), rel=1e-3
    )
