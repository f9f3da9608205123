"""A discrete PID controller with a bounded output and integrator anti-windup.

The controller works on an error ``e = setpoint - measurement`` sampled at irregular times
(camera frames arrive when they arrive), so every update takes the sample's time and
integrates over the real interval. Three choices keep it well behaved on a drone:

* **Bounded output.** The command is clipped to ``[-out_limit, out_limit]`` (a velocity
  limit, for the landing controller).
* **Anti-windup by conditional integration** (also called clamping): the integrator does
  not grow while the output is saturated in the direction the error pushes it, and the
  integral term alone is clipped to ``[-i_limit, i_limit]``. A long excursion (a gust, a
  lost marker) therefore does not leave a large integral that overshoots afterwards.
* **Derivative on the error's rate, low-pass filtered** with a first-order filter of time
  constant ``d_tau_s``, and zero on the first sample (no derivative kick).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from skyquery.errors import ParamError


@dataclass(frozen=True)
class PIDParams:
    """Gains and limits of a :class:`PID`.

    Parameters
    ----------
    kp : float
        Proportional gain (output units per error unit).
    ki : float
        Integral gain (output units per error unit-second).
    kd : float
        Derivative gain (output units per error unit per second).
    out_limit : float
        The output is clipped to ``[-out_limit, out_limit]``.
    i_limit : float
        The integral term ``ki * integral`` is clipped to ``[-i_limit, i_limit]`` (and
        never beyond ``out_limit``).
    d_tau_s : float
        Time constant of the derivative's low-pass filter; 0 turns the filter off.
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    out_limit: float = math.inf
    i_limit: float = math.inf
    d_tau_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "d_tau_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ParamError(f"PID {name} must be a finite number >= 0, got {v!r}")
        if not self.out_limit > 0.0:
            raise ParamError(f"PID out_limit must be > 0, got {self.out_limit!r}")
        if not self.i_limit >= 0.0:
            raise ParamError(f"PID i_limit must be >= 0, got {self.i_limit!r}")


class PID:
    """One PID loop.

    Parameters
    ----------
    params : PIDParams
        Gains and limits.

    Examples
    --------
    >>> pid = PID(PIDParams(kp=2.0, ki=1.0, out_limit=1.0, i_limit=0.5))
    >>> pid.update(0.25, now_s=0.0)  # 2 * 0.25; no interval yet, so no integral
    0.5
    >>> pid.update(0.25, now_s=1.0)  # 0.5 + 1 * 0.25 * 1 s
    0.75
    """

    def __init__(self, params: PIDParams) -> None:
        self.params = params
        self._integral = 0.0
        self._last_t_s: float | None = None
        self._last_e = 0.0
        self._d = 0.0

    @property
    def integral_term(self) -> float:
        """The integral's contribution to the output now (``ki * integral``)."""
        return self.params.ki * self._integral

    def reset(self) -> None:
        """Forget the integral, the derivative and the last sample's time."""
        self._integral = 0.0
        self._last_t_s = None
        self._last_e = 0.0
        self._d = 0.0

    def update(self, error: float, now_s: float) -> float:
        """The bounded output for the error sampled at ``now_s``.

        Raises
        ------
        ParamError
            The error is not finite, or time went backwards.
        """
        if not math.isfinite(error):
            raise ParamError(f"PID expects a finite error, got {error!r}")
        p = self.params
        dt = 0.0
        if self._last_t_s is not None:
            dt = now_s - self._last_t_s
            if not dt >= 0.0:
                raise ParamError(
                    f"PID expects non-decreasing times, got {now_s!r} after {self._last_t_s!r}"
                )
        if dt > 0.0:
            raw_d = (error - self._last_e) / dt
            a = dt / (p.d_tau_s + dt)
            self._d += a * (raw_d - self._d)
        unsat = p.kp * error + p.ki * self._integral + p.kd * self._d
        # Conditional integration: integrate unless the output is already saturated and
        # the error would drive it further into the limit.
        saturating = abs(unsat) >= p.out_limit and unsat * error > 0.0
        if p.ki > 0.0 and dt > 0.0 and not saturating:
            self._integral += error * dt
            bound = min(p.i_limit, p.out_limit) / p.ki
            self._integral = min(max(self._integral, -bound), bound)
        self._last_t_s = now_s
        self._last_e = error
        out = p.kp * error + p.ki * self._integral + p.kd * self._d
        return min(max(out, -p.out_limit), p.out_limit)
