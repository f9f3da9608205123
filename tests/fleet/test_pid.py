"""The PID loop: hand-computed outputs, the output bound, anti-windup, bad input."""

from __future__ import annotations

import math

import pytest

from skyquery.errors import ParamError
from skyquery.fleet.pid import PID, PIDParams


def test_proportional_and_integral_by_hand() -> None:
    """Output = kp*e + ki*sum(e*dt), by hand: 2, then 2 + 0.5 = 2.5, then 1 + 0.5*2 = 2."""
    pid = PID(PIDParams(kp=2.0, ki=0.5))
    assert pid.update(1.0, now_s=10.0) == pytest.approx(2.0)
    assert pid.update(1.0, now_s=11.0) == pytest.approx(2.5)
    assert pid.update(0.5, now_s=13.0) == pytest.approx(1.0 + 0.5 * (1.0 + 0.5 * 2.0))


def test_derivative_by_hand_and_no_kick_on_first_sample() -> None:
    """kd * de/dt: no derivative on the first sample, then 0.5 * (1 - 0) / 0.25 = 2."""
    pid = PID(PIDParams(kp=0.0, kd=0.5))
    assert pid.update(0.0, now_s=0.0) == 0.0
    assert pid.update(1.0, now_s=0.25) == pytest.approx(2.0)
    # With a filter of tau = dt the derivative moves half-way: 0.5 * 0.5 * 4 = 1.
    filt = PID(PIDParams(kp=0.0, kd=0.5, d_tau_s=0.25))
    filt.update(0.0, now_s=0.0)
    assert filt.update(1.0, now_s=0.25) == pytest.approx(1.0)


def test_output_is_bounded() -> None:
    """A huge error gives exactly the limit, in both directions."""
    pid = PID(PIDParams(kp=10.0, out_limit=1.5))
    assert pid.update(100.0, now_s=0.0) == 1.5
    assert pid.update(-100.0, now_s=0.1) == -1.5


def test_anti_windup_no_integration_while_saturated() -> None:
    """10 s saturated at +1 leaves no integral: the first small negative error acts at once.

    Without anti-windup the integral would be 5 * 10 = 50 and the output would stay at +1
    for about 50 s after the error reversed.
    """
    pid = PID(PIDParams(kp=1.0, ki=1.0, out_limit=1.0, i_limit=1.0))
    for k in range(101):
        assert pid.update(5.0, now_s=k * 0.1) == 1.0
    assert pid.integral_term == 0.0
    assert pid.update(-0.5, now_s=10.1) == pytest.approx(-0.5 - 0.05)


def test_integral_term_is_clamped() -> None:
    """A small steady error integrates up to i_limit and no further: 0.1*0.5 + 0.3 = 0.35."""
    pid = PID(PIDParams(kp=0.1, ki=1.0, out_limit=1.0, i_limit=0.3))
    out = 0.0
    for k in range(101):
        out = pid.update(0.5, now_s=k * 0.1)
    assert pid.integral_term == pytest.approx(0.3)
    assert out == pytest.approx(0.35)
    # And unwinds at once when the error changes sign: 0.1 * -0.5 + (0.3 - 0.05).
    assert pid.update(-0.5, now_s=10.1) == pytest.approx(-0.05 + 0.25)


def test_reset_forgets_the_integral() -> None:
    """After reset the next output is proportional only."""
    pid = PID(PIDParams(kp=1.0, ki=1.0))
    pid.update(1.0, 0.0)
    pid.update(1.0, 1.0)
    pid.reset()
    assert pid.update(1.0, 5.0) == 1.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kp": -1.0}, "kp must be a finite number >= 0"),
        ({"kp": 1.0, "ki": math.nan}, "ki must be a finite number >= 0"),
        ({"kp": 1.0, "out_limit": 0.0}, "out_limit must be > 0"),
        ({"kp": 1.0, "i_limit": -2.0}, "i_limit must be >= 0, got -2.0"),
        ({"kp": 1.0, "d_tau_s": -0.1}, "d_tau_s must be a finite number >= 0"),
    ],
)
def test_bad_params(kwargs: dict[str, float], match: str) -> None:
    """Each bad gain or limit is refused with what was expected."""
    with pytest.raises(ParamError, match=match):
        PIDParams(**kwargs)


def test_bad_updates() -> None:
    """A non-finite error and time going backwards are refused."""
    pid = PID(PIDParams(kp=1.0))
    with pytest.raises(ParamError, match="finite error, got nan"):
        pid.update(math.nan, 0.0)
    pid.update(0.0, 5.0)
    with pytest.raises(ParamError, match=r"non-decreasing times, got 4\.0 after 5\.0"):
        pid.update(0.0, 4.0)
