"""Per-flight telemetry biases estimated while aligning: the compass bias and the GPS offset.

Compass bias
------------
A consumer compass is off by a few degrees, and the error is nearly constant over a
flight, so it does not average out the way white noise does: every landmark seen at a
distance ``r`` from the camera is misplaced by about ``r * bias``. The images give the
drone's displacement between two key frames in the camera's own frame (the tracked
groups move rigidly), and rotating it by the compass heading at the first key frame puts
it in the world frame, turned by the compass bias. The GPS displacement over the same
interval is not turned (its bias varies slowly, so a difference over seconds is accurate
to well under a metre). The angle between the two, accumulated as sums of cross and dot
products over the flight (a length-weighted circular mean), is the compass bias.

GPS offset
----------
Where a frame is aligned to global groups, the difference between the image-based
position and the GPS position is the GPS bias relative to the map. It is remembered and,
decaying with the GPS bias's correlation time, shifts the poses of frames that cannot be
aligned to the map (new ground, textureless frames) into the map's frame. It never moves
the landmark observations, which must stay independent draws of the GPS so that the map
converges as flights accumulate.
"""

from __future__ import annotations

import math

import numpy as np

from skyquery.arrays import FloatArray


class CompassBias:
    """Running estimate of the compass bias (radians, added to the compass heading).

    Parameters
    ----------
    min_baseline_m : float
        Summed GPS displacement before :attr:`value_rad` departs from 0.

    Examples
    --------
    >>> b = CompassBias(min_baseline_m=10.0)
    >>> b.add((10.0, 0.0), (10.0 * math.cos(0.05), 10.0 * math.sin(0.05)))
    True
    >>> round(b.value_rad, 6)
    0.05
    """

    #: Largest angle (radians) between image and GPS displacement that counts as a sample.
    MAX_ANGLE_RAD = math.radians(15.0)

    def __init__(self, min_baseline_m: float) -> None:
        self.min_baseline_m = float(min_baseline_m)
        self.cross = 0.0
        self.dot = 0.0
        self.baseline_m = 0.0
        self.n = 0

    def add(self, d_img_m: tuple[float, float], d_gps_m: tuple[float, float]) -> bool:
        """Add one interval's image and GPS displacements; False when it was rejected."""
        li = math.hypot(*d_img_m)
        lg = math.hypot(*d_gps_m)
        if li < 3.0 or lg < 3.0 or abs(li - lg) > 0.25 * lg + 1.0:
            return False
        cr = d_img_m[0] * d_gps_m[1] - d_img_m[1] * d_gps_m[0]
        dt = d_img_m[0] * d_gps_m[0] + d_img_m[1] * d_gps_m[1]
        if abs(math.atan2(cr, dt)) > self.MAX_ANGLE_RAD:
            return False
        self.cross += cr
        self.dot += dt
        self.baseline_m += lg
        self.n += 1
        return True

    @property
    def ready(self) -> bool:
        """Whether enough displacement has been seen for the estimate to be applied."""
        return self.baseline_m >= self.min_baseline_m and self.dot > 0

    @property
    def value_rad(self) -> float:
        """The estimate, or 0 before :attr:`ready`."""
        return math.atan2(self.cross, self.dot) if self.ready else 0.0


class GpsOffset:
    """The GPS position's offset from the map, measured where frames align to it.

    Parameters
    ----------
    tau_s : float
        Correlation time of the GPS bias: the last measurement decays towards 0 over it.
    smooth_s : float
        Time constant of the exponential smoothing of the measurements (GPS white noise).
    """

    def __init__(self, tau_s: float, smooth_s: float = 2.0) -> None:
        self.tau_s = float(tau_s)
        self.smooth_s = float(smooth_s)
        self._off = np.zeros(2)
        self._t: float | None = None

    def update(self, t: float, off_xy_m: tuple[float, float]) -> None:
        """Add a measurement ``map position - GPS position`` at time ``t``."""
        m = np.asarray(off_xy_m, dtype=np.float64)
        if self._t is None:
            self._off = m
        else:
            a = min(max(t - self._t, 0.0) / self.smooth_s, 1.0)
            self._off = (1 - a) * self.at(t) + a * m
        self._t = t

    def age_s(self, t: float) -> float:
        """Seconds since the last measurement (infinite before any)."""
        return math.inf if self._t is None else abs(t - self._t)

    def at(self, t: float) -> FloatArray:
        """The offset to apply at time ``t`` (0 before any measurement)."""
        if self._t is None:
            return np.zeros(2)
        return np.asarray(self._off * math.exp(-abs(t - self._t) / self.tau_s), dtype=np.float64)


class AnchorOffset:
    """The telemetry's offset to an absolute frame (a reference orthophoto, GCPs).

    Measured where a frame is placed absolutely (``absolute pose - telemetry pose`` in
    position and heading), smoothed over ``smooth_s``, and applied to the frames in
    between for ``max_age_s`` after the last measurement: their observations and poses
    then live in the absolute frame instead of the GPS one. Unlike :class:`GpsOffset` it
    does not decay: within ``max_age_s`` the GPS bias hardly moves, and past it the
    offset is not used at all.

    Examples
    --------
    >>> a = AnchorOffset(max_age_s=10.0)
    >>> a.update(0.0, (1.0, -2.0), 0.01)
    >>> a.fresh(5.0), a.fresh(11.0)
    (True, False)
    >>> [round(v, 2) for v in a.value()]
    [1.0, -2.0, 0.01]
    """

    def __init__(self, max_age_s: float, smooth_s: float = 2.0) -> None:
        self.max_age_s = float(max_age_s)
        self.smooth_s = float(smooth_s)
        self._off = np.zeros(3)
        self._t: float | None = None
        #: Measurements taken.
        self.n = 0

    def update(
        self, t: float, off_xy_m: tuple[float, float], off_yaw_rad: float, smooth: bool = True
    ) -> None:
        """Add a measurement ``absolute - telemetry`` at time ``t`` (``smooth=False``: an
        estimate that is already smoothed replaces the last one)."""
        m = np.array([off_xy_m[0], off_xy_m[1], math.remainder(off_yaw_rad, 2 * math.pi)])
        if self._t is None or not self.fresh(t) or not smooth:
            self._off = m
        else:
            a = min(max(t - self._t, 0.0) / self.smooth_s, 1.0)
            a = max(a, 0.2)  # key frames close together still move the estimate
            self._off = (1 - a) * self._off + a * m
        self._t = t
        self.n += 1

    def fresh(self, t: float) -> bool:
        """Whether a measurement was taken within ``max_age_s`` of ``t``."""
        return self._t is not None and abs(t - self._t) <= self.max_age_s

    def value(self) -> tuple[float, float, float]:
        """The offset ``(dx_m, dy_m, dyaw_rad)`` (zeros before any measurement)."""
        return float(self._off[0]), float(self._off[1]), float(self._off[2])
