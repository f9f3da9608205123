"""The telemetry prior of each frame, and the fall-backs when the telemetry is bad.

Every aligner starts from the pose the drone reports. :class:`PriorTracker` turns the
stream of :class:`~skyquery.align.types.TelemetryFix` into a prior pose and the list of
what was wrong with it:

* a **missing heading** is replaced by the direction of travel (from the last fixes), or
  by the last known heading when the drone hovers;
* a **GPS jump** (a move faster than ``max_speed_mps`` since the last good fix) is replaced
  by the last good position moved on at the last good velocity;
* a **telemetry gap** (samples further apart than ``max_gap_s``) keeps the interpolated
  position but is flagged;
* a missing height falls back to the last known height.

``usable`` says whether the fix may feed the landmark estimates (the GPS averaging): only
clean fixes do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from skyquery.align.params import AlignParams
from skyquery.align.types import TelemetryFix
from skyquery.geo.camera import Pose

#: Height used when no fix ever had one (the paper's 60 m survey altitude).
DEFAULT_H_M = 60.0


@dataclass(frozen=True)
class Prior:
    """A frame's telemetry prior."""

    pose: Pose | None
    problems: tuple[str, ...]
    usable: bool


class PriorTracker:
    """Stateful: feed fixes in frame order with :meth:`update`."""

    def __init__(self, params: AlignParams) -> None:
        self.params = params
        self._last: tuple[float, float, float] | None = None  # t, x, y of the last good fix
        self._vel = (0.0, 0.0)
        self._yaw: float | None = None
        self._h: float | None = None

    def update(self, fix: TelemetryFix) -> Prior:
        """The prior of the next frame."""
        p = self.params
        problems: list[str] = []
        x, y, h, yaw = fix.x_m, fix.y_m, fix.h_m, fix.yaw_rad
        if fix.gap_s > p.max_gap_s:
            problems.append(f"telemetry gap of {fix.gap_s:.1f} s")
        pos_ok = math.isfinite(x) and math.isfinite(y)
        if pos_ok and self._last is not None:
            t0, x0, y0 = self._last
            dt = max(fix.t - t0, 1e-3)
            if math.hypot(x - x0, y - y0) > p.max_speed_mps * dt + 3.0:
                problems.append("GPS jump")
                pos_ok = False
        if not pos_ok:
            if self._last is None:
                if "GPS jump" not in problems:
                    problems.append("no GPS position")
                return Prior(None, tuple(problems), False)
            if "GPS jump" not in problems:
                problems.append("no GPS position")
            t0, x0, y0 = self._last
            dt = fix.t - t0
            x, y = x0 + self._vel[0] * dt, y0 + self._vel[1] * dt
        else:
            if self._last is not None:
                t0, x0, y0 = self._last
                dt = fix.t - t0
                if dt > 1e-6:
                    # Smoothed velocity: GPS white noise over one frame would dominate it.
                    a = min(dt / 0.5, 1.0)
                    vx, vy = (x - x0) / dt, (y - y0) / dt
                    self._vel = (
                        (1 - a) * self._vel[0] + a * vx,
                        (1 - a) * self._vel[1] + a * vy,
                    )
            self._last = (fix.t, x, y)
        if not (math.isfinite(h) and h > 0):
            problems.append("no height")
            h = self._h if self._h is not None else DEFAULT_H_M
        else:
            self._h = h
        if not math.isfinite(yaw):
            problems.append("missing heading")
            speed = math.hypot(*self._vel)
            if speed > 1.0:
                yaw = math.atan2(self._vel[1], self._vel[0])
            elif self._yaw is not None:
                yaw = self._yaw
            else:
                yaw = math.pi / 2
        else:
            self._yaw = yaw
        return Prior(Pose(x, y, h, yaw), tuple(problems), not problems)
