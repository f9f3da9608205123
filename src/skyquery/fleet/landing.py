"""Precision landing on the pad's ArUco marker: a state machine around two PID loops.

:class:`LandingController` turns marker fixes (:func:`skyquery.fleet.aruco.detect_marker`)
into ENU velocity commands for a vehicle in GUIDED mode (MAVLink
``SET_POSITION_TARGET_LOCAL_NED`` with velocities; :meth:`SimVehicle.set_velocity_target
<skyquery.fleet.physics.SimVehicle.set_velocity_target>` in the simulator). Each call of
:meth:`LandingController.update` returns a :class:`LandingCommand` with the state it is in:

``descend``
    The marker is seen (or was, moments ago) and the vehicle is within the alignment cone
    (``max(align_min_m, align_slope * alt_m)`` of horizontal error): it centres and
    descends, slower near the ground.
``hold``
    The error is outside the cone, or the marker was lost less than ``lost_hold_s`` ago:
    it centres (or holds over its estimate) at constant altitude.
``final``
    Below ``commit_alt_m`` the marker no longer fits the frame. Once aligned within
    ``land_tolerance_m`` there, the vehicle descends the last metre on its estimate of
    the pad.
``search``
    The marker has been lost for ``lost_hold_s``: it climbs (to ``search_alt_m`` at most)
    to widen the view, holding over its estimate or the pad's GPS position.
``gps_fallback``
    The marker has been lost for ``search_timeout_s``: it lands on GPS (towards the pad's
    GPS position when one is given, else straight down). A fix seen again above
    ``commit_alt_m`` resumes the precision landing.
``landed``
    ``alt_m`` is at most ``landed_alt_m``: all commands are zero.

Between fixes the controller keeps an **estimate** of where the pad is relative to the
vehicle: the last fix, moved by the vehicle's own velocity when the caller passes it
(``vel_enu_mps``, as MAVLink's GLOBAL_POSITION_INT carries it). This is how ArduPilot's
precision landing bridges camera frames and the last metre, where the marker is too close
to be seen whole. Without velocities, a fix is trusted for ``fix_max_age_s``.

The horizontal loops are two :class:`~skyquery.fleet.pid.PID` controllers (east, north)
on the estimated offset, with anti-windup and the output bounded by the PID's
``out_limit`` (the horizontal speed limit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from skyquery.errors import ParamError
from skyquery.fleet.aruco import MarkerFix
from skyquery.fleet.pid import PID, PIDParams

#: The states of the landing, in the order a normal landing meets them.
STATES = ("hold", "descend", "final", "landed", "search", "gps_fallback")


def _default_pid() -> PIDParams:
    return PIDParams(kp=10.0, ki=5.0, out_limit=3.0, i_limit=1.5)


@dataclass(frozen=True)
class LandingParams:
    """How the landing controller flies.

    Parameters
    ----------
    pid : PIDParams
        The horizontal loop (per axis): metres of offset in, m/s out.
    descent_mps : float
        Descent speed while aligned, above ``slow_alt_m``.
    final_descent_mps : float
        Descent speed at and below ``commit_alt_m`` (the speed at touchdown).
    slow_alt_m : float
        Below this the descent slows linearly towards ``final_descent_mps``.
    climb_mps : float
        Climb speed while searching.
    align_slope : float
        Allowed horizontal error per metre of altitude to keep descending.
    align_min_m : float
        The alignment cone's floor.
    land_tolerance_m : float
        The horizontal error within which the final descent starts.
    commit_alt_m : float
        Below this height the final descent flies on the estimate.
    landed_alt_m : float
        At or below this height the vehicle counts as landed.
    lost_hold_s : float
        How long a lost marker is waited for, holding, before climbing.
    search_alt_m : float
        The highest the search climbs.
    search_timeout_s : float
        How long after losing the marker the GPS landing starts.
    fix_max_age_s : float
        Without vehicle velocities, how long a fix counts as current.
    """

    pid: PIDParams = field(default_factory=_default_pid)
    descent_mps: float = 0.8
    final_descent_mps: float = 0.5
    slow_alt_m: float = 3.0
    climb_mps: float = 0.6
    align_slope: float = 0.2
    align_min_m: float = 0.1
    land_tolerance_m: float = 0.1
    commit_alt_m: float = 1.2
    landed_alt_m: float = 0.02
    lost_hold_s: float = 1.0
    search_alt_m: float = 15.0
    search_timeout_s: float = 12.0
    fix_max_age_s: float = 0.5

    def __post_init__(self) -> None:
        positive = (
            "descent_mps",
            "final_descent_mps",
            "slow_alt_m",
            "climb_mps",
            "align_min_m",
            "land_tolerance_m",
            "commit_alt_m",
            "search_alt_m",
            "search_timeout_s",
            "fix_max_age_s",
        )
        for name in (*positive, "align_slope", "landed_alt_m", "lost_hold_s"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0 or (v == 0 and name in positive):
                need = "> 0" if name in positive else ">= 0"
                raise ParamError(f"landing {name} must be a finite number {need}, got {v!r}")
        if self.final_descent_mps > self.descent_mps:
            raise ParamError(
                f"landing final_descent_mps ({self.final_descent_mps}) must be at most "
                f"descent_mps ({self.descent_mps})"
            )
        if not self.landed_alt_m < self.commit_alt_m < self.search_alt_m:
            raise ParamError(
                "landing heights must satisfy landed_alt_m < commit_alt_m < search_alt_m, got "
                f"{self.landed_alt_m}, {self.commit_alt_m} and {self.search_alt_m}"
            )
        if self.lost_hold_s >= self.search_timeout_s:
            raise ParamError(
                f"landing lost_hold_s ({self.lost_hold_s}) must be below search_timeout_s "
                f"({self.search_timeout_s})"
            )


@dataclass(frozen=True)
class LandingCommand:
    """A velocity command in the region frame (ENU, m/s) and the controller's state."""

    vx_mps: float
    vy_mps: float
    vz_mps: float
    state: str


class LandingController:
    """Flies a vehicle down onto the pad's marker (see the module docstring).

    Parameters
    ----------
    params : LandingParams
        Speeds, tolerances and timeouts.

    Examples
    --------
    >>> c = LandingController()
    >>> c.update(None, alt_m=10.0, now_s=0.0).state  # nothing seen yet: wait a moment
    'hold'
    >>> c.update(None, alt_m=10.0, now_s=2.0).state  # still nothing: climb and look
    'search'
    """

    def __init__(self, params: LandingParams | None = None) -> None:
        self.params = params or LandingParams()
        self._pid_e = PID(self.params.pid)
        self._pid_n = PID(self.params.pid)
        self.state = "hold"
        self._est: tuple[float, float] | None = None  # pad minus vehicle, ENU metres
        self._est_t_s = 0.0
        self._fix_t_s: float | None = None
        self._start_s: float | None = None
        self._last_t_s: float | None = None

    @property
    def estimate_m(self) -> tuple[float, float] | None:
        """The pad's estimated offset ``(east, north)`` from the vehicle, if any."""
        return self._est

    def update(
        self,
        fix: MarkerFix | None,
        alt_m: float,
        now_s: float,
        *,
        vel_enu_mps: tuple[float, float] | None = None,
        gps_offset_m: tuple[float, float] | None = None,
    ) -> LandingCommand:
        """The command for this moment.

        Parameters
        ----------
        fix : MarkerFix or None
            This frame's marker fix, or None (not seen, or no new frame).
        alt_m : float
            The vehicle's height above the pad.
        now_s : float
            The time of the fix and of the command (the vehicles' clock).
        vel_enu_mps : (float, float), optional
            The vehicle's horizontal velocity over ground, to carry the estimate.
        gps_offset_m : (float, float), optional
            The pad's position minus the vehicle's, both by GPS: where ``search`` holds and
            ``gps_fallback`` lands when the marker is gone.

        Raises
        ------
        ParamError
            ``alt_m`` or ``now_s`` is not finite, or time went backwards.
        """
        if not (math.isfinite(alt_m) and math.isfinite(now_s)):
            raise ParamError(
                f"landing update expects a finite alt_m and now_s, got {alt_m!r}, {now_s!r}"
            )
        if self._last_t_s is not None and now_s < self._last_t_s:
            raise ParamError(
                "landing update expects non-decreasing times, "
                f"got {now_s!r} after {self._last_t_s!r}"
            )
        self._last_t_s = now_s
        p = self.params
        if self.state == "landed" or alt_m <= p.landed_alt_m:
            self.state = "landed"
            return LandingCommand(0.0, 0.0, 0.0, "landed")
        self._propagate(fix, now_s, vel_enu_mps)
        if self._start_s is None:
            self._start_s = now_s
        seen_s = self._start_s if self._fix_t_s is None else self._fix_t_s
        lost_s = 0.0 if fix is not None else now_s - seen_s
        self.state = self._next_state(fix is not None, alt_m, lost_s, vel_enu_mps is not None)
        return self._command(alt_m, now_s, gps_offset_m)

    # ----- the estimate and the state ------------------------------------------------
    def _propagate(
        self, fix: MarkerFix | None, now_s: float, vel: tuple[float, float] | None
    ) -> None:
        if fix is not None:
            self._est = fix.offset_m
            self._fix_t_s = now_s
        elif self._est is not None and vel is not None:
            dt = now_s - self._est_t_s
            self._est = (self._est[0] - vel[0] * dt, self._est[1] - vel[1] * dt)
        self._est_t_s = now_s

    def _next_state(self, seen: bool, alt_m: float, lost_s: float, carried: bool) -> str:
        p = self.params
        if self.state == "final":  # committed: the last metre flies on the estimate
            return "final"
        if self.state == "gps_fallback" and not (seen and alt_m > p.commit_alt_m):
            return "gps_fallback"
        if not (seen or carried or lost_s <= p.fix_max_age_s):
            self._est = None  # a stale fix that nothing carries is no estimate
        if not seen and lost_s > p.lost_hold_s:
            return "search" if lost_s < p.search_timeout_s else "gps_fallback"
        if self._est is None:
            return "hold"
        err = math.hypot(*self._est)
        if alt_m <= p.commit_alt_m:
            return "final" if err <= p.land_tolerance_m else "hold"
        return "descend" if err <= max(p.align_min_m, p.align_slope * alt_m) else "hold"

    def _command(
        self, alt_m: float, now_s: float, gps_offset_m: tuple[float, float] | None
    ) -> LandingCommand:
        p, s = self.params, self.state
        target = self._est
        # GPS landing steers by GPS alone; the search holds over the estimate while it has one.
        if s == "gps_fallback" or (s == "search" and target is None):
            target = gps_offset_m
        if target is None:
            # Nothing to steer by: stop, and start the loops afresh when there is again.
            self._pid_e.reset()
            self._pid_n.reset()
            vx = vy = 0.0
        else:
            vx = self._pid_e.update(target[0], now_s)
            vy = self._pid_n.update(target[1], now_s)
            h = math.hypot(vx, vy)
            if h > p.pid.out_limit:  # bound the speed, not each axis alone
                vx, vy = vx * p.pid.out_limit / h, vy * p.pid.out_limit / h
        if s in ("descend", "gps_fallback"):
            vz = -self._descent_mps(alt_m)
        elif s == "final":
            vz = -p.final_descent_mps
        elif s == "search":
            vz = min(p.climb_mps, max(p.search_alt_m - alt_m, 0.0))
        else:
            vz = 0.0
        return LandingCommand(vx, vy, vz, s)

    def _descent_mps(self, alt_m: float) -> float:
        p = self.params
        if alt_m >= p.slow_alt_m:
            return p.descent_mps
        f = max(alt_m - p.commit_alt_m, 0.0) / max(p.slow_alt_m - p.commit_alt_m, 1e-9)
        return p.final_descent_mps + f * (p.descent_mps - p.final_descent_mps)
