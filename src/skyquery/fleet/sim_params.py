"""The simulated autopilot's settings under ArduCopter's parameter names (PARAM_VALUE).

A ground station reads parameters on connecting (QGroundControl waits for them), so the
simulator serves its :class:`~skyquery.fleet.physics.VehicleParams` with ArduCopter's names
and units. They are read-only over MAVLink: a PARAM_SET is answered with the value in force.
"""

from __future__ import annotations

from skyquery.fleet.physics import VehicleParams


def param_table(p: VehicleParams) -> list[tuple[str, float]]:
    """``(name, value)`` pairs in ArduCopter's units (cm, cm/s, mAh, s)."""
    cap_mah = p.battery_wh / (3.7 * p.cells) * 1000.0
    return [
        ("WPNAV_SPEED", p.max_speed_mps * 100.0),
        ("WPNAV_SPEED_UP", p.climb_mps * 100.0),
        ("WPNAV_SPEED_DN", p.descent_mps * 100.0),
        ("WPNAV_ACCEL", p.accel_mps2 * 100.0),
        ("WPNAV_RADIUS", p.wp_radius_m * 100.0),
        ("LAND_SPEED", p.land_speed_mps * 100.0),
        ("LAND_SPEED_HIGH", p.land_speed_high_mps * 100.0),
        ("RTL_ALT", p.rtl_alt_m * 100.0),
        ("GUID_TIMEOUT", p.guided_timeout_s),
        ("BATT_CAPACITY", cap_mah),
        ("BATT_LOW_MAH", cap_mah * p.fs_batt_low_pct / 100.0),
        ("BATT_CRT_MAH", cap_mah * p.fs_batt_crit_pct / 100.0),
        ("BATT_FS_LOW_ACT", 2.0),  # RTL
        ("BATT_FS_CRT_ACT", 1.0),  # LAND
        ("FS_GCS_ENABLE", 1.0),  # RTL
        ("FS_GCS_TIMEOUT", p.fs_gcs_timeout_s),
        ("DISARM_DELAY", p.disarm_delay_s),
        ("PLND_ENABLED", 1.0),
        ("PLND_TYPE", 1.0),  # companion computer (LANDING_TARGET)
        ("PLND_TIMEOUT", p.precland_timeout_s),
    ]
