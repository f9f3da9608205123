"""The simulated drone: waypoint kinematics, a battery and noisy GPS, compass and barometer.

The true motion is exact and vectorised: on each leg the drone first turns on the spot to
face the next waypoint (at ``yaw_rate_dps``), then flies straight with a trapezoidal speed
profile (accelerate at ``accel_mps2`` to at most ``speed_mps``, cruise, brake to a stop on the
waypoint). So it reaches every waypoint exactly and never exceeds its speed limit, and any
instant can be sampled without integrating. The gimbal keeps the camera at nadir (pitch and
roll 0), as a survey mission does.

The sensors are what a consumer drone reports, each from published figures:

* **GPS**: DJI quotes a hovering accuracy of +-1.5 m horizontally with GNSS (Mini 2, Mini 3,
  Mavic 3 spec sheets, "Hovering Accuracy Range"). Most of that error is slowly varying
  (satellite geometry, ionosphere, multipath), so it is a first-order Gauss-Markov bias (a
  random walk pulled back to zero, stationary std ``gps_bias_m`` = 1.5 m per axis,
  correlation time ``gps_tau_s`` = 120 s) plus white noise of 0.3 m (receiver jitter).
* **Compass**: a calibrated consumer magnetometer is good to about 1-3 degrees (e.g. the
  HMC5883L datasheet's 1-2 degree heading accuracy; more near steel and power lines), so a
  constant bias of ``compass_bias_deg`` = 2.5 degrees with a seeded sign, plus 0.5 degree
  white noise.
* **Barometer**: DJI quotes +-0.5 m vertical hovering accuracy with GNSS; the barometric
  height drifts with the weather (Gauss-Markov, std 0.5 m, 300 s) plus 0.1 m noise.
* **Telemetry** at 10 Hz, the rate of DJI's SRT subtitle track and flight logs.
* **Battery**: 77 Wh and about 100 W in flight (Mavic 3: 5000 mAh at 15.4 V, 46 min hover
  time, i.e. 77 Wh / 0.77 h = 100 W).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.signal import lfilter

from skyquery.arrays import FloatArray
from skyquery.errors import ParamError
from skyquery.flight.model import Telemetry
from skyquery.geo.crs import Region, wrap_angle_rad, yaw_rad_ccw_east_to_deg_cw_north
from skyquery.sim.table_file import read_table_file


@dataclass(frozen=True)
class DroneParams:
    """Kinematics, battery and sensor noise of a simulated drone (defaults: see module doc).

    Parameters
    ----------
    alt_m : float
        Flight height above the take-off ground (60 m, the paper's altitude).
    speed_mps : float
        Cruise speed limit (10 m/s; a Mavic 3 allows 15 m/s in normal mode).
    accel_mps2 : float
        Acceleration and braking (2 m/s2, a smooth survey profile).
    yaw_rate_dps : float
        Turn rate on the spot (60 deg/s; DJI allows up to 200 deg/s).
    battery_wh, power_w : float
        Battery capacity and mean electrical power in flight.
    gps_bias_m, gps_tau_s, gps_noise_m : float
        GPS bias (stationary std per axis), its correlation time, white noise std.
    compass_bias_deg, compass_noise_deg : float
        Compass bias magnitude and white noise std.
    baro_bias_m, baro_tau_s, baro_noise_m : float
        Barometer drift std, its correlation time, white noise std.
    telemetry_hz : float
        Telemetry rate.
    """

    alt_m: float = 60.0
    speed_mps: float = 10.0
    accel_mps2: float = 2.0
    yaw_rate_dps: float = 60.0
    battery_wh: float = 77.0
    power_w: float = 100.0
    gps_bias_m: float = 1.5
    gps_tau_s: float = 120.0
    gps_noise_m: float = 0.3
    compass_bias_deg: float = 2.5
    compass_noise_deg: float = 0.5
    baro_bias_m: float = 0.5
    baro_tau_s: float = 300.0
    baro_noise_m: float = 0.1
    telemetry_hz: float = 10.0

    def __post_init__(self) -> None:
        positive = (
            "alt_m",
            "speed_mps",
            "accel_mps2",
            "yaw_rate_dps",
            "battery_wh",
            "power_w",
            "gps_tau_s",
            "baro_tau_s",
            "telemetry_hz",
        )
        for name in positive:
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ParamError(f"drone {name} must be a finite number > 0, got {v!r}")
        for name in (
            "gps_bias_m",
            "gps_noise_m",
            "compass_bias_deg",
            "compass_noise_deg",
            "baro_bias_m",
            "baro_noise_m",
        ):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ParamError(f"drone {name} must be a finite number >= 0, got {v!r}")
        if self.alt_m > 500:
            raise ParamError(f"drone alt_m must be <= 500 m, got {self.alt_m!r}")
        if self.speed_mps > 30:
            raise ParamError(f"drone speed_mps must be <= 30 m/s, got {self.speed_mps!r}")


@dataclass(frozen=True)
class Route:
    """Waypoints in the region frame (metres), flown in order; ``loop`` repeats the route.

    Examples
    --------
    >>> Route.from_dict({"waypoints_m": [[0, 0], [100, 0]]}).length_m
    100.0
    """

    waypoints_m: FloatArray
    loop: bool = False

    def __post_init__(self) -> None:
        wp = np.asarray(self.waypoints_m, dtype=np.float64)
        if wp.ndim != 2 or wp.shape[1] != 2 or len(wp) < 2 or not np.all(np.isfinite(wp)):
            raise ParamError(
                f"a route needs at least 2 finite [x_m, y_m] waypoints, got shape {wp.shape}"
            )
        keep = np.concatenate([[True], np.any(np.diff(wp, axis=0) != 0, axis=1)])
        wp = wp[keep]
        if len(wp) < 2:
            raise ParamError("a route needs 2 distinct waypoints, got one repeated point")
        if self.loop and np.any(wp[0] != wp[-1]):
            wp = np.vstack([wp, wp[:1]])
        object.__setattr__(self, "waypoints_m", wp)

    @property
    def length_m(self) -> float:
        """Length of one pass."""
        return float(np.sum(np.hypot(*np.diff(self.waypoints_m, axis=0).T)))

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "route") -> Route:
        """Read ``{"waypoints_m": [[x, y], ...], "loop": bool}``."""
        if "waypoints_m" not in d:
            raise ParamError(f"{source}: expected a 'waypoints_m' list, found keys {sorted(d)}")
        return cls(np.asarray(d["waypoints_m"], dtype=np.float64), bool(d.get("loop", False)))

    @classmethod
    def from_json(cls, path: str | Path) -> Route:
        """Read a route JSON file."""
        return cls.from_dict(read_table_file(path, "route"), source=str(path))

    @classmethod
    def from_file(cls, path: str | Path) -> Route:
        """Read a route from a ``.json`` or ``.toml`` file (the same keys in both)."""
        return cls.from_dict(read_table_file(path, "route"), source=str(path))

    @classmethod
    def lawnmower(cls, bounds_m: tuple[float, float, float, float], spacing_m: float) -> Route:
        """A boustrophedon survey over a rectangle, lines running east-west."""
        x0, y0, x1, y1 = bounds_m
        if not (x1 > x0 and y1 > y0 and spacing_m > 0):
            raise ParamError(f"lawnmower needs a non-empty box and spacing > 0, got {bounds_m}")
        ys = np.arange(y0, y1 + 1e-9, spacing_m)
        pts = []
        for k, y in enumerate(ys):
            xs = (x0, x1) if k % 2 == 0 else (x1, x0)
            pts += [(xs[0], y), (xs[1], y)]
        return cls(np.asarray(pts, dtype=np.float64))


@dataclass(frozen=True)
class TrueStates:
    """The drone's true state at sample times (parallel columns)."""

    t_s: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    h_m: FloatArray
    yaw_rad: FloatArray
    speed_mps: FloatArray
    leg: npt.NDArray[np.int64]


@dataclass(frozen=True)
class _Seg:
    t0: float
    t1: float
    p0: tuple[float, float]
    p1: tuple[float, float]
    yaw0: float
    yaw1: float
    v_peak: float
    t_acc: float
    leg: int


@dataclass
class Trajectory:
    """The exact true flight along a route (see the module docstring for the motion model).

    Times are seconds since the start of the route. After the last waypoint the drone
    hovers there (or, for a looping route, flies the route again).
    """

    route: Route
    params: DroneParams = field(default_factory=DroneParams)

    def __post_init__(self) -> None:
        p = self.params
        wp = self.route.waypoints_m
        segs: list[_Seg] = []
        t = 0.0
        yaw = math.atan2(wp[1, 1] - wp[0, 1], wp[1, 0] - wp[0, 0])
        rate = math.radians(p.yaw_rate_dps)
        for k in range(len(wp) - 1):
            a, b = (float(wp[k, 0]), float(wp[k, 1])), (float(wp[k + 1, 0]), float(wp[k + 1, 1]))
            target = math.atan2(b[1] - a[1], b[0] - a[0])
            dyaw = float(wrap_angle_rad(target - yaw))
            if abs(dyaw) > 1e-12:
                dt = abs(dyaw) / rate
                segs.append(_Seg(t, t + dt, a, a, yaw, yaw + dyaw, 0.0, 0.0, k))
                t += dt
            yaw = target
            d = math.hypot(b[0] - a[0], b[1] - a[1])
            v_peak = min(p.speed_mps, math.sqrt(p.accel_mps2 * d))
            t_acc = v_peak / p.accel_mps2
            t_cruise = (d - v_peak * t_acc) / v_peak
            dt = 2 * t_acc + t_cruise
            segs.append(_Seg(t, t + dt, a, b, yaw, yaw, v_peak, t_acc, k))
            t += dt
        self._segs = segs
        self._t0 = np.array([s.t0 for s in segs])
        self.duration_s = t

    def sample(self, t_s: npt.ArrayLike) -> TrueStates:
        """True states at route times ``t_s`` (seconds since the route's start)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
        tt = np.mod(t, self.duration_s) if self.route.loop else np.clip(t, 0.0, self.duration_s)
        k = np.clip(np.searchsorted(self._t0, tt, side="right") - 1, 0, len(self._segs) - 1)
        x = np.empty_like(tt)
        y = np.empty_like(tt)
        yaw = np.empty_like(tt)
        v = np.zeros_like(tt)
        leg = np.empty(len(tt), dtype=np.int64)
        a = self.params.accel_mps2
        for i in np.unique(k):
            s = self._segs[int(i)]
            m = k == i
            tau = np.clip(tt[m] - s.t0, 0.0, s.t1 - s.t0)
            leg[m] = s.leg
            if s.v_peak == 0.0:  # turning on the spot
                f = tau / (s.t1 - s.t0)
                x[m], y[m] = s.p0
                yaw[m] = s.yaw0 + f * (s.yaw1 - s.yaw0)
                continue
            T = s.t1 - s.t0
            ta = s.t_acc
            dist = np.where(
                tau < ta,
                0.5 * a * tau**2,
                np.where(
                    tau <= T - ta,
                    0.5 * a * ta**2 + s.v_peak * (tau - ta),
                    0.5 * a * ta**2
                    + s.v_peak * (T - 2 * ta)
                    + s.v_peak * (tau - (T - ta))
                    - 0.5 * a * (tau - (T - ta)) ** 2,
                ),
            )
            v[m] = np.where(
                tau < ta, a * tau, np.where(tau <= T - ta, s.v_peak, a * np.maximum(T - tau, 0.0))
            )
            d_total = math.hypot(s.p1[0] - s.p0[0], s.p1[1] - s.p0[1])
            f = np.clip(dist / d_total, 0.0, 1.0)
            x[m] = s.p0[0] + f * (s.p1[0] - s.p0[0])
            y[m] = s.p0[1] + f * (s.p1[1] - s.p0[1])
            yaw[m] = s.yaw0
        if not self.route.loop:
            v = np.where(t >= self.duration_s, 0.0, v)
        return TrueStates(
            t_s=t,
            x_m=x,
            y_m=y,
            h_m=np.full_like(t, self.params.alt_m),
            yaw_rad=np.asarray(wrap_angle_rad(yaw), dtype=np.float64),
            speed_mps=v,
            leg=leg,
        )


def _gauss_markov(
    rng: np.random.Generator, n: int, dt_s: float, sigma: float, tau_s: float
) -> FloatArray:
    """A stationary first-order Gauss-Markov process (std ``sigma``, correlation ``tau_s``)."""
    phi = math.exp(-dt_s / tau_s)
    w = rng.normal(0.0, sigma * math.sqrt(1.0 - phi * phi), n)
    w[0] = rng.normal(0.0, sigma)
    return np.asarray(lfilter([1.0], [1.0, -phi], w), dtype=np.float64)


def telemetry_times(duration_s: float, hz: float) -> FloatArray:
    """Route times of the telemetry samples: ``0, 1/hz, ...`` up to ``duration_s``."""
    n = math.floor(duration_s * hz + 1e-9) + 1
    return np.arange(n, dtype=np.float64) / hz


def simulate_telemetry(
    traj: Trajectory,
    region: Region,
    duration_s: float,
    start_t: float,
    seed: int,
    source: str = "simulator",
) -> tuple[Telemetry, TrueStates]:
    """Noisy telemetry at ``telemetry_hz`` over ``duration_s``, and the true states it came from.

    Columns: ``t`` (Unix seconds), ``lon``, ``lat`` (from the noisy GPS), ``alt_m`` (the
    barometer), ``yaw_deg`` (the compass, clockwise from north), and extras ``speed_mps``
    (GPS ground speed, noisy) and ``battery_pct``.
    """
    p = traj.params
    tr = telemetry_times(duration_s, p.telemetry_hz)
    truth = traj.sample(tr)
    n = len(tr)
    dt = 1.0 / p.telemetry_hz
    rng = np.random.default_rng([seed, 101])
    bx = _gauss_markov(rng, n, dt, p.gps_bias_m, p.gps_tau_s)
    by = _gauss_markov(rng, n, dt, p.gps_bias_m, p.gps_tau_s)
    gx = truth.x_m + bx + rng.normal(0.0, p.gps_noise_m, n)
    gy = truth.y_m + by + rng.normal(0.0, p.gps_noise_m, n)
    sign = 1.0 if rng.uniform() < 0.5 else -1.0
    yaw_noisy = (
        truth.yaw_rad
        - math.radians(sign * p.compass_bias_deg)
        + np.radians(rng.normal(0.0, p.compass_noise_deg, n))
    )
    alt = (
        truth.h_m
        + _gauss_markov(rng, n, dt, p.baro_bias_m, p.baro_tau_s)
        + rng.normal(0.0, p.baro_noise_m, n)
    )
    lon, lat = region.to_lonlat(gx, gy)
    speed = np.abs(truth.speed_mps + rng.normal(0.0, 0.1, n))
    battery = np.clip(100.0 - 100.0 * p.power_w * tr / 3600.0 / p.battery_wh, 0.0, 100.0)
    tel = Telemetry.from_columns(
        t=start_t + tr,
        lon=lon,
        lat=lat,
        alt_m=alt,
        yaw_deg=yaw_rad_ccw_east_to_deg_cw_north(yaw_noisy),
        extra={"speed_mps": speed, "battery_pct": battery},
        source=source,
        sort=False,
    )
    return tel, truth
