"""The simulated vehicle's parameter bundles, mission items and read-outs (plain data).

:class:`~skyquery.fleet.physics.SimVehicle` takes and gives these; they hold no behaviour
beyond their checks, so the MAVLink server, the mission and the landing loop can use them
without the vehicle model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from skyquery.arrays import FloatArray
from skyquery.errors import ParamError, SkyQueryError

#: MAVLink MAV_CMD numbers of the mission items the vehicle executes.
CMD_NAV_WAYPOINT = 16
CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_CHANGE_SPEED = 178
NAV_COMMANDS = (CMD_NAV_WAYPOINT, CMD_NAV_RETURN_TO_LAUNCH, CMD_NAV_LAND, CMD_NAV_TAKEOFF)
SUPPORTED_COMMANDS = (*NAV_COMMANDS, CMD_DO_CHANGE_SPEED)


class VehicleRejectedError(SkyQueryError, RuntimeError):
    """The simulated autopilot refused a command (wrong mode, not armed, a failed check)."""


@dataclass(frozen=True)
class WindParams:
    """Wind: a mean vector plus Gauss-Markov gusts per horizontal axis.

    Parameters
    ----------
    mean_east_mps, mean_north_mps : float
        The steady wind (the direction it blows towards).
    gust_std_mps : float
        Stationary standard deviation of the gusts per axis.
    gust_tau_s : float
        Correlation time of the gusts.
    """

    mean_east_mps: float = 0.0
    mean_north_mps: float = 0.0
    gust_std_mps: float = 0.0
    gust_tau_s: float = 3.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = float(getattr(self, f.name))
            if not math.isfinite(v) or abs(v) > 30.0:
                raise ParamError(f"wind {f.name} must be finite and within 30, got {v!r}")
        if self.gust_std_mps < 0 or self.gust_tau_s <= 0:
            raise ParamError(
                f"wind gust_std_mps must be >= 0 and gust_tau_s > 0, got "
                f"{self.gust_std_mps!r} and {self.gust_tau_s!r}"
            )


@dataclass(frozen=True)
class VehicleParams:
    """Performance, battery, sensor and failsafe settings (ArduCopter's names in brackets).

    Parameters
    ----------
    max_speed_mps : float
        Horizontal speed limit in AUTO, RTL and GUIDED [WPNAV_SPEED].
    climb_mps, descent_mps : float
        Vertical speed limits [WPNAV_SPEED_UP, WPNAV_SPEED_DN].
    accel_mps2 : float
        Horizontal acceleration limit [WPNAV_ACCEL].
    land_speed_mps, land_speed_high_mps : float
        LAND descent below and above 10 m [LAND_SPEED, LAND_SPEED_HIGH].
    wp_radius_m : float
        A waypoint counts as reached within this distance [WPNAV_RADIUS].
    rtl_alt_m : float
        RTL climbs to at least this height before flying home [RTL_ALT].
    guided_timeout_s : float
        A GUIDED velocity target lapses (the vehicle stops) after this [GUID_TIMEOUT].
    battery_wh, hover_power_w, drag_power_w_per_mps3, climb_power_w_per_mps : float
        Capacity and the power model (see the module docstring).
    cells : int
        Li-ion/LiPo cells in series (the voltage: 3.5 to 4.2 V per cell with charge).
    charge_power_w : float
        Charging power on a charger.
    arm_min_pct, fs_batt_low_pct, fs_batt_crit_pct : float
        Arming floor and battery failsafes [BATT_ARM_*, BATT_LOW_*, BATT_CRT_*].
    fs_gcs_timeout_s : float
        Ground-station heartbeat timeout that triggers RTL [FS_GCS_TIMEOUT].
    disarm_delay_s : float
        Auto-disarm when armed on the ground this long [DISARM_DELAY]; 0 disables it.
    gps_error_m, gps_tau_s, gps_noise_m : float
        GPS bias (horizontal RMS), its correlation time, white noise per axis.
    gps_fix_after_s : float
        Seconds after start before the GPS has a 3D fix.
    wind_reject_tau_s : float
        How fast the velocity loop learns the wind.
    tilt_drag_per_mps : float
        Air-relative drag, as a tilt (radians per m/s of airspeed, small-angle).
    precland_timeout_s : float
        A landing target older than this is ignored [PLND_TIMEOUT].
    ground_substep_s : float
        The simulation's longest internal step while the vehicle stands disarmed on the
        ground (in flight it is always 20 ms). Nothing moves then, and what changes (the
        charge, the GPS bias and the gusts) is exact for any step, so a long step makes
        hours on a pad cheap on an accelerated clock; the default keeps 20 ms (and the
        seeded noise of every earlier run).
    """

    max_speed_mps: float = 10.0
    climb_mps: float = 2.5
    descent_mps: float = 1.5
    accel_mps2: float = 2.5
    land_speed_mps: float = 0.5
    land_speed_high_mps: float = 1.5
    wp_radius_m: float = 2.0
    rtl_alt_m: float = 15.0
    guided_timeout_s: float = 3.0
    battery_wh: float = 77.0
    hover_power_w: float = 100.0
    drag_power_w_per_mps3: float = 0.025
    climb_power_w_per_mps: float = 18.0
    cells: int = 4
    charge_power_w: float = 65.0
    arm_min_pct: float = 20.0
    fs_batt_low_pct: float = 15.0
    fs_batt_crit_pct: float = 8.0
    fs_gcs_timeout_s: float = 5.0
    disarm_delay_s: float = 10.0
    gps_error_m: float = 1.5
    gps_tau_s: float = 120.0
    gps_noise_m: float = 0.3
    gps_fix_after_s: float = 2.0
    wind_reject_tau_s: float = 2.0
    tilt_drag_per_mps: float = 0.02
    precland_timeout_s: float = 1.0
    ground_substep_s: float = 0.02

    def __post_init__(self) -> None:
        nonneg = {
            "drag_power_w_per_mps3",
            "climb_power_w_per_mps",
            "arm_min_pct",
            "fs_batt_low_pct",
            "fs_batt_crit_pct",
            "disarm_delay_s",
            "gps_error_m",
            "gps_noise_m",
            "gps_fix_after_s",
            "tilt_drag_per_mps",
            "charge_power_w",
        }
        for f in fields(self):
            v = float(getattr(self, f.name))
            if not math.isfinite(v) or v < 0 or (v == 0 and f.name not in nonneg):
                need = ">= 0" if f.name in nonneg else "> 0"
                raise ParamError(f"vehicle {f.name} must be a finite number {need}, got {v!r}")
        if self.ground_substep_s > 10.0:
            raise ParamError(
                f"vehicle ground_substep_s must be at most 10 s, got {self.ground_substep_s!r}"
            )
        if self.arm_min_pct > 100 or self.fs_batt_crit_pct > self.fs_batt_low_pct:
            raise ParamError(
                "vehicle battery thresholds must satisfy crit <= low and arm <= 100, got "
                f"crit {self.fs_batt_crit_pct}, low {self.fs_batt_low_pct}, arm {self.arm_min_pct}"
            )


@dataclass(frozen=True)
class NavItem:
    """One mission item, as the vehicle stores it (a MISSION_ITEM_INT, decoded).

    ``lon``/``lat`` are degrees (0, 0 means "here"), ``alt_m`` is above home
    (MAV_FRAME_GLOBAL_RELATIVE_ALT), ``param1`` is the hold time of a waypoint and
    ``param2`` the speed of a DO_CHANGE_SPEED.
    """

    command: int
    lon: float = 0.0
    lat: float = 0.0
    alt_m: float = 0.0
    param1: float = 0.0
    param2: float = 0.0


@dataclass(frozen=True)
class GpsFix:
    """A GPS reading: WGS84 degrees, height above home, and the same in the local frame."""

    lon: float
    lat: float
    alt_m: float
    x_m: float
    y_m: float
    fix_type: int
    satellites: int


@dataclass(frozen=True)
class Attitude:
    """Roll and pitch (radians, MAVLink's signs: roll right and pitch nose-up positive) and
    the heading ``yaw_rad`` (counter-clockwise from east)."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float


@dataclass(frozen=True)
class BatteryState:
    """The battery as BATTERY_STATUS reports it."""

    remaining_pct: float
    voltage_v: float
    current_a: float
    used_wh: float
    charging: bool


@dataclass(frozen=True)
class VehicleEvent:
    """Something the autopilot announces: ``kind`` is ``"text"`` (a STATUSTEXT, with its
    ``severity`` as MAV_SEVERITY), ``"reached"`` (mission item ``seq``), ``"mode"``,
    ``"armed"``, ``"disarmed"`` or ``"landed"``."""

    t_s: float
    kind: str
    text: str = ""
    seq: int = -1
    severity: int = 6


@dataclass(frozen=True)
class TruthLog:
    """The true pose at the log's rate (parallel columns; ``t_s`` simulated Unix seconds,
    ``yaw_rad`` counter-clockwise from east)."""

    t_s: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    z_m: FloatArray
    yaw_rad: FloatArray
    pitch_rad: FloatArray
    roll_rad: FloatArray

    def __len__(self) -> int:
        return len(self.t_s)
