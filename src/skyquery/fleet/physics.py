"""A simulated multicopter and its autopilot, in pure Python, with no MAVLink in it.

:class:`SimVehicle` is the contract between the fleet package's parts: the MAVLink server
(:mod:`skyquery.fleet.vehicle_sim`) wraps one per instance, and the precision-landing loop
(:mod:`skyquery.fleet.landing`) drives one in-process. Everything is stepped: nothing
moves until :meth:`SimVehicle.step` is called, so a run is exactly repeatable for a seed.

Its parameter bundles, mission items and read-outs are plain data in
:mod:`skyquery.fleet.vehicle_types`, re-exported here.

Frames and units
    Positions are in the region's local frame (:class:`skyquery.geo.crs.Region`): x east,
    y north, z up, metres; z = 0 is the ground at home. Velocities are ENU m/s. Headings
    (``yaw_rad``) are radians counter-clockwise from east, as everywhere inside SkyQuery;
    the MAVLink server converts them to MAVLink's clockwise-from-north at the boundary.

Time
    ``t_s`` is the vehicle's simulated Unix time: ``start_s`` plus the sum of the steps.
    The MAVLink server steps each vehicle up to the shared :class:`~skyquery.fleet.clock.
    SimClock`'s ``now_s()``; an in-process loop calls ``step(dt_s)`` itself.

What the autopilot does (a subset of ArduCopter 4.x, with its parameter names)
    * **Modes** (:data:`skyquery.fleet.modes.MODES`): GUIDED (position targets from
      :meth:`goto`, velocity targets from :meth:`set_velocity_target`, which lapse after
      ``guided_timeout_s`` = 3 s as ArduCopter's do, and :meth:`takeoff`), AUTO (runs the
      uploaded mission), LOITER/BRAKE (hold the position), RTL (climb to ``rtl_alt_m``, fly
      home, land), LAND (descend at ``land_speed_high_mps`` above 10 m, ``land_speed_mps``
      below, holding position or, with a fresh :meth:`landing_target`, moving over it as
      ArduCopter's precision landing does). STABILIZE and ALT_HOLD are accepted on the
      ground only (they need a pilot's sticks in the air).
    * **Arming checks** (:meth:`arm` returns the ArduCopter "PreArm:" reason when it
      refuses): a 3D GPS fix (``gps_fix_after_s`` after start), an armable mode, battery
      above ``arm_min_pct``, on the ground. Home is set to the GPS position at arming. The
      vehicle disarms itself on touchdown and ``disarm_delay_s`` after arming on the ground
      without taking off.
    * **Mission items** (:class:`NavItem`): NAV_WAYPOINT (16, with hold time), NAV_TAKEOFF
      (22), NAV_LAND (21), NAV_RETURN_TO_LAUNCH (20), DO_CHANGE_SPEED (178). Item 0 is home
      and is skipped, as in ArduPilot. A waypoint is reached within ``wp_radius_m``; the
      mission then loiters at its last item, as ArduCopter's does.
    * **Failsafes**: battery below ``fs_batt_low_pct`` -> RTL, below ``fs_batt_crit_pct`` ->
      LAND; :meth:`gcs_lost` (the MAVLink server calls it when no ground-station heartbeat
      came for ``fs_gcs_timeout_s``) while flying -> RTL (FS_GCS_ENABLE = 1).

Physics and sensors (the simplifications are deliberate and listed in docs/fleet.md)
    * The navigation filter's position is the true position plus the GPS bias, so a
      GPS-only landing ends about one GPS error from its target. The velocity estimate is
      exact and the barometer is not modelled (the altitude is true).
    * The commanded velocity follows the guidance with acceleration limits. Wind is a mean
      vector plus seeded Gauss-Markov gusts; the velocity loop learns the wind with time
      constant ``wind_reject_tau_s``, so a steady wind is rejected and a gust pushes the
      vehicle until the loop catches up.
    * The GPS bias is a Gauss-Markov process, horizontal RMS ``gps_error_m``, correlation
      ``gps_tau_s``, plus white noise ``gps_noise_m`` in the reported fixes.
    * The battery drains at hover power plus parasitic drag (``drag_power_w_per_mps3`` times
      the cube of the airspeed, so head wind costs energy) plus climb power; it charges
      on a charger (:meth:`add_charger`) when landed and disarmed within its radius.
    * Roll and pitch are those that would produce the acceleration plus the drag (a
      point-mass tilt model); there are no rotor dynamics.

Examples
--------
>>> v = SimVehicle(-83.5, 41.6, seed=1)
>>> v.step(3.0)                    # GPS fix after 2 s
>>> v.set_mode("GUIDED"); v.arm()
>>> v.takeoff(10.0)
>>> for _ in range(300): v.step(0.05)
>>> round(v.true_position_enu_m()[2])
10
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field, replace

import numpy as np

from skyquery.arrays import FloatArray
from skyquery.errors import ParamError
from skyquery.fleet.clock import DEFAULT_START_S
from skyquery.fleet.modes import mode_by_name
from skyquery.fleet.vehicle_types import CMD_DO_CHANGE_SPEED as CMD_DO_CHANGE_SPEED
from skyquery.fleet.vehicle_types import CMD_NAV_LAND as CMD_NAV_LAND
from skyquery.fleet.vehicle_types import CMD_NAV_RETURN_TO_LAUNCH as CMD_NAV_RETURN_TO_LAUNCH
from skyquery.fleet.vehicle_types import CMD_NAV_TAKEOFF as CMD_NAV_TAKEOFF
from skyquery.fleet.vehicle_types import CMD_NAV_WAYPOINT as CMD_NAV_WAYPOINT
from skyquery.fleet.vehicle_types import NAV_COMMANDS as NAV_COMMANDS
from skyquery.fleet.vehicle_types import SUPPORTED_COMMANDS as SUPPORTED_COMMANDS
from skyquery.fleet.vehicle_types import Attitude as Attitude
from skyquery.fleet.vehicle_types import BatteryState as BatteryState
from skyquery.fleet.vehicle_types import GpsFix as GpsFix
from skyquery.fleet.vehicle_types import NavItem as NavItem
from skyquery.fleet.vehicle_types import TruthLog as TruthLog
from skyquery.fleet.vehicle_types import VehicleEvent as VehicleEvent
from skyquery.fleet.vehicle_types import VehicleParams as VehicleParams
from skyquery.fleet.vehicle_types import VehicleRejectedError as VehicleRejectedError
from skyquery.fleet.vehicle_types import WindParams as WindParams
from skyquery.geo.crs import Region

G_MPS2 = 9.80665
#: The largest internal physics step; longer steps are split (on the ground, disarmed:
#: ``VehicleParams.ground_substep_s``).
MAX_SUBSTEP_S = 0.02
#: Time constant of the velocity loop (how fast the velocity follows its target).
VEL_TAU_S = 0.4


@dataclass
class _Charger:
    x_m: float
    y_m: float
    radius_m: float


@dataclass
class _State:
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    ax: float = 0.0
    ay: float = 0.0
    yaw: float = math.pi / 2  # facing north
    wind_est_x: float = 0.0
    wind_est_y: float = 0.0
    gust_x: float = 0.0
    gust_y: float = 0.0
    bias_x: float = 0.0
    bias_y: float = 0.0


@dataclass
class _Guided:
    pos: tuple[float, float, float] | None = None  # estimated-frame target
    vel: tuple[float, float, float] | None = None
    vel_t_s: float = 0.0


@dataclass
class _Mission:
    items: list[NavItem] = field(default_factory=list)
    current: int = 0
    target: tuple[float, float, float] | None = None  # estimated-frame target of the item
    hold_until_s: float | None = None
    landing: bool = False
    #: The phase of a return: "" (none), "climb", "home" (flying back) or "land".
    rtl: str = ""


class SimVehicle:
    """A multicopter with an ArduCopter-like autopilot (see the module docstring).

    Parameters
    ----------
    home_lon, home_lat : float
        Where it stands at start (WGS84 degrees).
    seed : int
        Seeds the GPS bias and the gusts.
    gps_error_m : float or None
        Overrides ``params.gps_error_m`` (horizontal RMS GPS bias).
    wind : WindParams
        The wind.
    params : VehicleParams
        Everything else.
    region : Region or None
        The local frame; None anchors one at home.
    start_s : float
        Simulated Unix time at start (a shared clock's ``start_s``).
    battery_pct : float
        Charge at start.
    sysid : int
        The MAVLink system id (kept here so logs can name the vehicle).
    """

    def __init__(
        self,
        home_lon: float,
        home_lat: float,
        *,
        seed: int = 0,
        gps_error_m: float | None = None,
        wind: WindParams | None = None,
        params: VehicleParams | None = None,
        region: Region | None = None,
        start_s: float = DEFAULT_START_S,
        battery_pct: float = 100.0,
        sysid: int = 1,
    ) -> None:
        p = params or VehicleParams()
        if gps_error_m is not None:
            p = replace(p, gps_error_m=float(gps_error_m))
        if not (0.0 <= battery_pct <= 100.0):
            raise ParamError(f"expected battery_pct in [0, 100], got {battery_pct!r}")
        self.params = p
        self.wind = wind or WindParams()
        self.region = region or Region("home", home_lon, home_lat)
        self.sysid = int(sysid)
        self._rng_gps = random.Random(f"gps-{seed}")
        self._rng_wind = random.Random(f"wind-{seed}")
        hx, hy = self.region.to_local([home_lon], [home_lat])
        s = _State(x=float(hx[0]), y=float(hy[0]))
        sig = p.gps_error_m / math.sqrt(2.0)
        s.bias_x = self._rng_gps.gauss(0.0, sig)
        s.bias_y = self._rng_gps.gauss(0.0, sig)
        s.gust_x = self._rng_wind.gauss(0.0, self.wind.gust_std_mps)
        s.gust_y = self._rng_wind.gauss(0.0, self.wind.gust_std_mps)
        s.wind_est_x = self.wind.mean_east_mps + s.gust_x
        s.wind_est_y = self.wind.mean_north_mps + s.gust_y
        self._s = s
        self._t0_s = float(start_s)
        self._t_s = float(start_s)
        self._mode = mode_by_name("STABILIZE")
        self._armed = False
        self._armed_at_s = 0.0
        self._airborne = False
        self._home_est: tuple[float, float] = (s.x + s.bias_x, s.y + s.bias_y)
        self._energy_wh = p.battery_wh * battery_pct / 100.0
        self._power_w = 0.0
        self._charging = False
        self._chargers: list[_Charger] = []
        self._guided = _Guided()
        self._mission = _Mission()
        self._speed_mps = p.max_speed_mps
        self._hold_est: tuple[float, float] | None = None
        self._land_target: tuple[float, float] | None = None
        self._land_target_t_s = -math.inf
        self._gcs_failsafe = False
        self._rtl_alt_m = p.rtl_alt_m
        self._batt_failsafe = 0  # 0 none, 1 low (RTL), 2 critical (LAND)
        self._events: list[VehicleEvent] = []
        self._log_period_s = 0.0
        self._log_next_s = math.inf
        self._log: list[tuple[float, float, float, float, float, float, float]] = []

    # ----------------------------------------------------------------- read-outs

    @property
    def t_s(self) -> float:
        """The vehicle's simulated Unix time."""
        return self._t_s

    @property
    def mode(self) -> str:
        """The flight mode's ArduCopter name."""
        return self._mode.name

    @property
    def armed(self) -> bool:
        """Whether the motors are armed."""
        return self._armed

    @property
    def on_ground(self) -> bool:
        """Whether the vehicle stands on the ground (landed or never took off)."""
        return not self._airborne

    @property
    def home_lonlat(self) -> tuple[float, float]:
        """Home as the autopilot knows it (the GPS position at arming)."""
        lon, lat = self.region.to_lonlat([self._home_est[0]], [self._home_est[1]])
        return float(lon[0]), float(lat[0])

    def true_position_enu_m(self) -> FloatArray:
        """The true position ``[x east, y north, z up]`` in metres, in the region frame."""
        s = self._s
        return np.array([s.x, s.y, s.z], dtype=np.float64)

    def true_velocity_enu_mps(self) -> FloatArray:
        """The true velocity over ground ``[east, north, up]`` in m/s."""
        s = self._s
        return np.array([s.vx, s.vy, s.vz], dtype=np.float64)

    def estimated_position_enu_m(self) -> FloatArray:
        """Where the autopilot believes it is: the true position plus the GPS bias."""
        s = self._s
        return np.array([s.x + s.bias_x, s.y + s.bias_y, s.z], dtype=np.float64)

    def gps_position(self) -> GpsFix:
        """A noisy GPS fix (bias plus white noise); fix type 3 once the fix is acquired."""
        s, p = self._s, self.params
        has_fix = self._t_s - self._t0_s >= p.gps_fix_after_s
        gx = s.x + s.bias_x + self._rng_gps.gauss(0.0, p.gps_noise_m)
        gy = s.y + s.bias_y + self._rng_gps.gauss(0.0, p.gps_noise_m)
        lon, lat = self.region.to_lonlat([gx], [gy])
        return GpsFix(
            float(lon[0]), float(lat[0]), s.z, gx, gy, 3 if has_fix else 1, 14 if has_fix else 3
        )

    @property
    def attitude(self) -> Attitude:
        """Roll, pitch (from acceleration and drag) and heading."""
        s, p = self._s, self.params
        air_x = s.vx - (self.wind.mean_east_mps + s.gust_x)
        air_y = s.vy - (self.wind.mean_north_mps + s.gust_y)
        tx = s.ax / G_MPS2 + p.tilt_drag_per_mps * air_x
        ty = s.ay / G_MPS2 + p.tilt_drag_per_mps * air_y
        if self.on_ground:
            tx = ty = 0.0
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        fwd = tx * c + ty * sn
        right = tx * sn - ty * c
        return Attitude(roll_rad=math.atan(right), pitch_rad=-math.atan(fwd), yaw_rad=s.yaw)

    @property
    def battery(self) -> BatteryState:
        """Charge, voltage (3.5 to 4.2 V per cell), current and energy used."""
        p = self.params
        frac = max(self._energy_wh / p.battery_wh, 0.0)
        volt = p.cells * (3.5 + 0.7 * frac)
        return BatteryState(
            remaining_pct=100.0 * frac,
            voltage_v=volt,
            current_a=self._power_w / volt,
            used_wh=p.battery_wh - self._energy_wh,
            charging=self._charging,
        )

    @property
    def mission_items(self) -> list[NavItem]:
        """The uploaded mission (item 0 is home)."""
        return list(self._mission.items)

    @property
    def mission_current(self) -> int:
        """The mission item being executed."""
        return self._mission.current

    def start_truth_log(self, hz: float) -> None:
        """Log the true pose at ``hz`` from now on (an autopilot's flight log, without the
        estimation error): what the simulator renders the survey video from."""
        if not (math.isfinite(hz) and 0.0 < hz <= 200.0):
            raise ParamError(f"expected a truth-log rate in (0, 200] Hz, got {hz!r}")
        self._log_period_s = 1.0 / hz
        self._log_next_s = self._t_s
        self._log = []

    def stop_truth_log(self) -> TruthLog:
        """Stop logging; returns what was logged since :meth:`start_truth_log`."""
        self._log_next_s = math.inf
        rows = np.asarray(self._log, dtype=np.float64).reshape(-1, 7)
        self._log = []
        return TruthLog(*(rows[:, k].copy() for k in range(7)))

    def pop_events(self) -> list[VehicleEvent]:
        """The events since the last call (oldest first)."""
        ev, self._events = self._events, []
        return ev

    # ----------------------------------------------------------------- commands

    def set_mode(self, name: str) -> None:
        """Switch flight mode; raises :class:`VehicleRejectedError` when it cannot be entered."""
        m = mode_by_name(name)
        if m.name in ("STABILIZE", "ALT_HOLD") and self._airborne:
            raise VehicleRejectedError(f"{m.name} needs a pilot in the air; the simulator has none")
        if m.name == "AUTO" and len(self._mission.items) < 2:
            raise VehicleRejectedError("AUTO needs a mission; none is uploaded")
        self._enter_mode(m.name)

    def arm(self) -> None:
        """Arm after ArduCopter's pre-arm checks (:class:`VehicleRejectedError` if they fail)."""
        if self._armed:
            return
        p = self.params
        reason = None
        if self._t_s - self._t0_s < p.gps_fix_after_s:
            reason = "PreArm: Need 3D Fix"
        elif not self._mode.armable:
            reason = f"Arm: Mode not armable ({self._mode.name})"
        elif self.battery.remaining_pct < p.arm_min_pct:
            reason = f"PreArm: Battery below minimum arming capacity ({p.arm_min_pct:g}%)"
        elif self._airborne:
            reason = "Arm: already flying"
        if reason is not None:
            raise VehicleRejectedError(reason)
        s = self._s
        self._home_est = (s.x + s.bias_x, s.y + s.bias_y)
        self._armed = True
        self._armed_at_s = self._t_s
        self._charging = False
        self._event("armed", "Arming motors")

    def disarm(self, *, force: bool = False) -> None:
        """Disarm; refused in the air unless ``force`` (which drops the vehicle, as a kill)."""
        if not self._armed:
            return
        if self._airborne and not force:
            raise VehicleRejectedError("Disarm: vehicle is flying (use force to kill the motors)")
        self._armed = False
        self._event("disarmed", "Disarming motors")

    def takeoff(self, alt_m: float) -> None:
        """Climb to ``alt_m`` above home in GUIDED (MAV_CMD_NAV_TAKEOFF)."""
        if not (math.isfinite(alt_m) and 1.0 <= alt_m <= 500.0):
            raise ParamError(f"expected a takeoff altitude in [1, 500] m, got {alt_m!r}")
        if self._mode.name != "GUIDED":
            raise VehicleRejectedError(f"takeoff needs GUIDED mode, the vehicle is in {self.mode}")
        if not self._armed:
            raise VehicleRejectedError("takeoff needs an armed vehicle")
        if self._airborne:
            raise VehicleRejectedError("takeoff refused: already flying")
        s = self._s
        self._airborne = True
        self._guided = _Guided(pos=(s.x + s.bias_x, s.y + s.bias_y, float(alt_m)))

    def goto(self, lon: float, lat: float, alt_m: float) -> None:
        """Fly to a point in GUIDED (SET_POSITION_TARGET_GLOBAL_INT, or a guided waypoint)."""
        self._need_guided_flying("goto")
        x, y = self.region.to_local([lon], [lat])
        self._guided = _Guided(pos=(float(x[0]), float(y[0]), float(alt_m)))

    def goto_enu(self, x_m: float, y_m: float, z_m: float) -> None:
        """Fly to a point of the local frame (as the autopilot estimates positions)."""
        self._need_guided_flying("goto")
        self._guided = _Guided(pos=(float(x_m), float(y_m), float(z_m)))

    def set_velocity_target(self, vx_mps: float, vy_mps: float, vz_mps: float) -> None:
        """Fly at an ENU velocity in GUIDED (SET_POSITION_TARGET_LOCAL_NED with velocities).

        The target lapses after ``guided_timeout_s`` without a new one, and the vehicle
        stops. Speeds are clipped to the vehicle's limits. A negative ``vz_mps`` on the
        ground does nothing; reaching the ground in GUIDED lands and disarms.
        """
        self._need_guided_flying("velocity target")
        p = self.params
        vals = (float(vx_mps), float(vy_mps), float(vz_mps))
        if not all(math.isfinite(v) for v in vals):
            raise ParamError(f"expected finite velocities, got {vals}")
        h = math.hypot(vals[0], vals[1])
        k = min(1.0, p.max_speed_mps / h) if h > 0 else 1.0
        vz = min(max(vals[2], -p.descent_mps), p.climb_mps)
        self._guided = _Guided(vel=(vals[0] * k, vals[1] * k, vz), vel_t_s=self._t_s)

    def landing_target(self, offset_east_m: float, offset_north_m: float) -> None:
        """A precision-landing fix: the pad's horizontal offset from the vehicle, in metres.

        This is what LANDING_TARGET carries once converted to the local frame. In LAND
        (and the landing phase of RTL or a mission) a fix younger than
        ``precland_timeout_s`` makes the vehicle move over the pad while it descends.
        """
        if not (math.isfinite(offset_east_m) and math.isfinite(offset_north_m)):
            raise ParamError(
                f"expected a finite landing-target offset, got {offset_east_m!r}, "
                f"{offset_north_m!r}"
            )
        s = self._s
        self._land_target = (s.x + s.bias_x + offset_east_m, s.y + s.bias_y + offset_north_m)
        self._land_target_t_s = self._t_s

    def upload_mission(self, items: list[NavItem]) -> None:
        """Replace the mission (item 0 is home); refused while AUTO is flying it."""
        for k, it in enumerate(items):
            if it.command not in SUPPORTED_COMMANDS:
                raise VehicleRejectedError(
                    f"mission item {k}: unsupported command {it.command} "
                    f"(expected one of {SUPPORTED_COMMANDS})"
                )
        if self._mode.name == "AUTO" and self._airborne:
            raise VehicleRejectedError("mission upload refused while AUTO is flying it")
        self._mission = _Mission(items=list(items), current=1 if len(items) > 1 else 0)

    def set_mission_current(self, seq: int) -> None:
        """Jump to mission item ``seq`` (MISSION_SET_CURRENT)."""
        if not (0 < seq < len(self._mission.items)):
            raise VehicleRejectedError(
                f"mission item {seq} does not exist (items 1..{len(self._mission.items) - 1})"
            )
        self._mission.current = seq
        self._mission.target = None

    def clear_mission(self) -> None:
        """Remove the mission (MISSION_CLEAR_ALL)."""
        self.upload_mission([])

    def gcs_heartbeat(self) -> None:
        """Note a heartbeat from the ground station (it re-arms the GCS failsafe)."""
        self._gcs_failsafe = False

    def gcs_lost(self) -> None:
        """The ground station has been silent for ``fs_gcs_timeout_s`` (the MAVLink server
        times it): a flying vehicle returns (RTL), once per loss."""
        if self._gcs_failsafe or not (self._airborne and self._armed):
            return
        self._gcs_failsafe = True
        self._event("text", "GCS Failsafe: no heartbeat, returning", severity=2)
        if self._mode.name not in ("RTL", "LAND"):
            self._enter_mode("RTL")

    def add_charger(self, lon: float, lat: float, radius_m: float = 0.5) -> None:
        """A charging pad: landed and disarmed within ``radius_m`` of it, the battery charges."""
        if not (math.isfinite(radius_m) and radius_m > 0):
            raise ParamError(f"expected a charger radius > 0 m, got {radius_m!r}")
        x, y = self.region.to_local([lon], [lat])
        self._chargers.append(_Charger(float(x[0]), float(y[0]), float(radius_m)))

    # ----------------------------------------------------------------- stepping

    def step(self, dt_s: float) -> None:
        """Advance the simulation by ``dt_s`` simulated seconds (split into small steps)."""
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ParamError(f"expected a step >= 0 s, got {dt_s!r}")
        # Disarmed on the ground nothing inside a step can arm or lift the vehicle (only a
        # command between steps can), so the whole step may use the long ground substep.
        sub = MAX_SUBSTEP_S if (self._armed or self._airborne) else self.params.ground_substep_s
        n = max(1, math.ceil(dt_s / sub - 1e-9))
        h = dt_s / n
        for _ in range(n):
            if h > 0:
                self._substep(h)

    def step_to(self, t_s: float) -> None:
        """Advance to simulated Unix time ``t_s`` (no-op when already there)."""
        if t_s > self._t_s:
            self.step(t_s - self._t_s)

    def _substep(self, dt: float) -> None:
        s, p, w = self._s, self.params, self.wind
        self._t_s += dt
        if self._t_s >= self._log_next_s:
            self._log_next_s += self._log_period_s
            if self._log_next_s <= self._t_s:  # a long ground substep: no backlog of rows
                self._log_next_s = self._t_s + self._log_period_s
            att = self.attitude
            self._log.append((self._t_s, s.x, s.y, s.z, s.yaw, att.pitch_rad, att.roll_rad))
        self._noise(dt)
        self._failsafes()
        wind_x = w.mean_east_mps + s.gust_x
        wind_y = w.mean_north_mps + s.gust_y
        a_w = dt / p.wind_reject_tau_s
        s.wind_est_x += (wind_x - s.wind_est_x) * min(a_w, 1.0)
        s.wind_est_y += (wind_y - s.wind_est_y) * min(a_w, 1.0)
        if self._airborne and self._armed:
            dvx, dvy, dvz = self._guidance()
            # The commanded velocity (without the wind residual) follows the guidance.
            cvx, cvy = s.vx - (wind_x - s.wind_est_x), s.vy - (wind_y - s.wind_est_y)
            # A first-order velocity loop (time constant VEL_TAU_S), acceleration-limited.
            f = min(dt / VEL_TAU_S, 1.0)
            ex, ey = (dvx - cvx) * f, (dvy - cvy) * f
            e = math.hypot(ex, ey)
            amax = p.accel_mps2 * dt
            k = 1.0 if e <= amax else amax / e
            s.ax, s.ay = ex * k / dt, ey * k / dt
            cvx, cvy = cvx + ex * k, cvy + ey * k
            dz = (dvz - s.vz) * f
            s.vz += max(-2.0 * amax, min(2.0 * amax, dz))
            s.vx = cvx + (wind_x - s.wind_est_x)
            s.vy = cvy + (wind_y - s.wind_est_y)
            s.x += s.vx * dt
            s.y += s.vy * dt
            s.z += s.vz * dt
            self._turn(dt)
            if s.z <= 0.0 and s.vz <= 0.0:
                self._touchdown()
        elif self._airborne:  # motors off in the air: it falls
            s.vz -= G_MPS2 * dt
            s.z += s.vz * dt
            s.x += s.vx * dt
            s.y += s.vy * dt
            if s.z <= 0.0:
                self._touchdown()
        else:
            s.vx = s.vy = s.vz = s.ax = s.ay = 0.0
            if (
                self._armed
                and p.disarm_delay_s > 0
                and self._t_s - self._armed_at_s >= p.disarm_delay_s
            ):
                self._armed = False
                self._event("disarmed", "Disarming motors (auto-disarm on the ground)")
        self._energy(dt, wind_x, wind_y)

    def _noise(self, dt: float) -> None:
        s, p, w = self._s, self.params, self.wind
        sig = p.gps_error_m / math.sqrt(2.0)
        phi = math.exp(-dt / p.gps_tau_s)
        q = sig * math.sqrt(max(1.0 - phi * phi, 0.0))
        s.bias_x = phi * s.bias_x + self._rng_gps.gauss(0.0, q)
        s.bias_y = phi * s.bias_y + self._rng_gps.gauss(0.0, q)
        if w.gust_std_mps > 0:
            phi = math.exp(-dt / w.gust_tau_s)
            q = w.gust_std_mps * math.sqrt(max(1.0 - phi * phi, 0.0))
            s.gust_x = phi * s.gust_x + self._rng_wind.gauss(0.0, q)
            s.gust_y = phi * s.gust_y + self._rng_wind.gauss(0.0, q)

    def _energy(self, dt: float, wind_x: float, wind_y: float) -> None:
        s, p = self._s, self.params
        self._charging = False
        if self._armed:
            air = math.hypot(s.vx - wind_x, s.vy - wind_y) if self._airborne else 0.0
            climb = max(s.vz, 0.0) * p.climb_power_w_per_mps
            self._power_w = p.hover_power_w + p.drag_power_w_per_mps3 * air**3 + climb
            if not self._airborne:
                self._power_w = 0.1 * p.hover_power_w  # spinning up on the ground
            self._energy_wh = max(self._energy_wh - self._power_w * dt / 3600.0, 0.0)
            if self._energy_wh == 0.0 and self._airborne:
                self._armed = False
                self._event("text", "Battery depleted: motors stopped", severity=0)
        else:
            self._power_w = 0.0
            if not self._airborne and self._energy_wh < p.battery_wh:
                for c in self._chargers:
                    if math.hypot(s.x - c.x_m, s.y - c.y_m) <= c.radius_m:
                        self._charging = True
                        self._energy_wh = min(
                            self._energy_wh + p.charge_power_w * dt / 3600.0, p.battery_wh
                        )
                        break

    def _failsafes(self) -> None:
        if not (self._airborne and self._armed):
            return
        p = self.params
        pct = 100.0 * self._energy_wh / p.battery_wh
        if pct < p.fs_batt_crit_pct and self._batt_failsafe < 2:
            self._batt_failsafe = 2
            self._event("text", "Battery Failsafe: critical battery, landing", severity=2)
            self._enter_mode("LAND")
        elif pct < p.fs_batt_low_pct and self._batt_failsafe < 1:
            self._batt_failsafe = 1
            self._event("text", "Battery Failsafe: low battery, returning", severity=2)
            if self._mode.name != "LAND":
                self._enter_mode("RTL")

    # ----------------------------------------------------------------- guidance

    def _need_guided_flying(self, what: str) -> None:
        if self._mode.name != "GUIDED":
            raise VehicleRejectedError(f"{what} needs GUIDED mode, the vehicle is in {self.mode}")
        if not (self._armed and self._airborne):
            raise VehicleRejectedError(f"{what} needs a flying vehicle (armed and airborne)")

    def _enter_mode(self, name: str) -> None:
        s = self._s
        prev = self._mode.name
        self._mode = mode_by_name(name)
        est = (s.x + s.bias_x, s.y + s.bias_y)
        self._hold_est = est
        if name == "GUIDED":
            self._guided = _Guided(pos=(est[0], est[1], s.z))
        if name == "RTL":
            self._start_rtl()
        if name == "AUTO":
            self._mission.target = None
            self._mission.hold_until_s = None
            self._mission.landing = False
            self._mission.rtl = ""
        if name != prev:
            self._event("mode", name)

    def _guidance(self) -> tuple[float, float, float]:
        """Desired ENU velocity for the current mode (positions in the estimated frame)."""
        m = self._mode.name
        if m == "GUIDED":
            return self._guided_velocity()
        if m == "AUTO":
            return self._auto_velocity()
        if m == "RTL":
            return self._rtl_velocity()
        if m == "LAND":
            return self._land_velocity()
        hold = self._hold_est or (0.0, 0.0)
        return self._toward(hold[0], hold[1], self._s.z)

    def _guided_velocity(self) -> tuple[float, float, float]:
        g = self._guided
        if g.vel is not None:
            if self._t_s - g.vel_t_s > self.params.guided_timeout_s:
                s = self._s
                self._guided = _Guided(pos=(s.x + s.bias_x, s.y + s.bias_y, s.z))
                return 0.0, 0.0, 0.0
            return g.vel
        if g.pos is not None:
            return self._toward(*g.pos)
        return 0.0, 0.0, 0.0

    def _toward(self, tx: float, ty: float, tz: float) -> tuple[float, float, float]:
        s, p = self._s, self.params
        ex, ey = tx - (s.x + s.bias_x), ty - (s.y + s.bias_y)
        d = math.hypot(ex, ey)
        v = min(self._speed_mps, math.sqrt(1.6 * p.accel_mps2 * d), 1.0 * d)
        vx, vy = (ex / d * v, ey / d * v) if d > 1e-9 else (0.0, 0.0)
        vz = min(max(1.0 * (tz - s.z), -p.descent_mps), p.climb_mps)
        return vx, vy, vz

    def _dist_est(self, tx: float, ty: float) -> float:
        s = self._s
        return math.hypot(tx - (s.x + s.bias_x), ty - (s.y + s.bias_y))

    def _land_velocity(self) -> tuple[float, float, float]:
        s, p = self._s, self.params
        if self._t_s - self._land_target_t_s <= p.precland_timeout_s and self._land_target:
            tx, ty = self._land_target
        else:
            tx, ty = self._hold_est or (s.x + s.bias_x, s.y + s.bias_y)
        vx, vy, _ = self._toward(tx, ty, s.z)
        vz = -(p.land_speed_high_mps if s.z > 10.0 else p.land_speed_mps)
        return vx, vy, vz

    def _start_rtl(self) -> None:
        hx, hy = self._home_est
        far = self._dist_est(hx, hy) > self.params.wp_radius_m
        self._mission.rtl = "climb" if far else "land"
        self._mission.landing = False
        self._rtl_alt_m = max(self.params.rtl_alt_m, self._s.z)
        if not far:
            self._hold_est = (hx, hy)

    def _rtl_velocity(self) -> tuple[float, float, float]:
        """ArduCopter's RTL: climb to RTL_ALT (or stay higher), fly home, land there."""
        s, p, ms = self._s, self.params, self._mission
        hx, hy = self._home_est
        if ms.rtl == "climb":
            if s.z < self._rtl_alt_m - 0.5:
                return 0.0, 0.0, min(p.climb_mps, self._rtl_alt_m - s.z + 0.5)
            ms.rtl = "home"
        if ms.rtl == "home":
            if self._dist_est(hx, hy) > 0.5 or math.hypot(s.vx, s.vy) > 0.5:
                return self._toward(hx, hy, self._rtl_alt_m)
            ms.rtl = "land"
            self._hold_est = (hx, hy)
        return self._land_velocity()

    def _auto_velocity(self) -> tuple[float, float, float]:
        s, p, ms = self._s, self.params, self._mission
        if ms.rtl:
            return self._rtl_velocity()
        while ms.current < len(ms.items):
            it = ms.items[ms.current]
            if it.command == CMD_DO_CHANGE_SPEED:
                if it.param2 > 0:
                    self._speed_mps = min(float(it.param2), p.max_speed_mps)
                self._advance_item()
                continue
            break
        if ms.current >= len(ms.items):  # mission over: hold the last point
            t = ms.target or (s.x + s.bias_x, s.y + s.bias_y, s.z)
            return self._toward(*t)
        it = ms.items[ms.current]
        if ms.target is None:
            ms.target = self._item_target(it)
        tx, ty, tz = ms.target
        if it.command == CMD_NAV_TAKEOFF:
            if abs(s.z - tz) < 0.5:
                self._advance_item()
            return 0.0, 0.0, min(max(tz - s.z, -p.descent_mps), p.climb_mps)
        if it.command == CMD_NAV_RETURN_TO_LAUNCH:
            self._start_rtl()
            return self._rtl_velocity()
        if it.command == CMD_NAV_LAND:
            if self._dist_est(tx, ty) > p.wp_radius_m and not ms.landing:
                return self._toward(tx, ty, s.z)
            ms.landing = True
            self._hold_est = (tx, ty)
            return self._land_velocity()
        # NAV_WAYPOINT
        reached = self._dist_est(tx, ty) <= p.wp_radius_m and abs(s.z - tz) <= 1.0
        if reached and ms.hold_until_s is None:
            ms.hold_until_s = self._t_s + max(it.param1, 0.0)
        if ms.hold_until_s is not None and self._t_s >= ms.hold_until_s:
            self._advance_item()
            return self._auto_velocity() if ms.current < len(ms.items) else (0.0, 0.0, 0.0)
        return self._toward(tx, ty, tz)

    def _item_target(self, it: NavItem) -> tuple[float, float, float]:
        s = self._s
        if it.lon == 0.0 and it.lat == 0.0:
            x, y = s.x + s.bias_x, s.y + s.bias_y
        else:
            xa, ya = self.region.to_local([it.lon], [it.lat])
            x, y = float(xa[0]), float(ya[0])
        z = it.alt_m if (it.alt_m > 0 or it.command != CMD_NAV_WAYPOINT) else s.z
        return x, y, z

    def _advance_item(self) -> None:
        ms = self._mission
        self._event("reached", f"Reached command #{ms.current}", seq=ms.current)
        last = ms.target
        ms.current += 1
        ms.target = None if ms.current < len(ms.items) else last
        ms.hold_until_s = None

    def _turn(self, dt: float) -> None:
        s = self._s
        if self._mode.name in ("AUTO", "RTL") and math.hypot(s.vx, s.vy) > 1.0:
            want = math.atan2(s.vy, s.vx)
            d = math.remainder(want - s.yaw, 2.0 * math.pi)
            step = math.radians(90.0) * dt
            s.yaw = math.remainder(s.yaw + max(-step, min(step, d)), 2.0 * math.pi)

    def _touchdown(self) -> None:
        s = self._s
        s.z = 0.0
        s.vx = s.vy = s.vz = s.ax = s.ay = 0.0
        self._airborne = False
        self._event("landed", "Landed")
        if self._armed:
            self._armed = False
            self._event("disarmed", "Disarming motors (landed)")
        self._mission.landing = False
        self._mission.rtl = ""
        self._batt_failsafe = 0

    def _event(self, kind: str, text: str = "", *, seq: int = -1, severity: int = 6) -> None:
        self._events.append(VehicleEvent(self._t_s, kind, text, seq, severity))
