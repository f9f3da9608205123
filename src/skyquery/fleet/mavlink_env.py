"""pymavlink, imported once for the fleet package, speaking MAVLink 2 with ArduPilot's dialect.

pymavlink picks its wire version from the ``MAVLINK20`` environment variable when it loads a
dialect, so that variable is set (unless the user set it) before the first import, and
``mavutil`` is pointed at the ``ardupilotmega`` dialect (a superset of ``common``).
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

mavutil.set_dialect("ardupilotmega")

__all__ = ["mav", "mavutil"]
