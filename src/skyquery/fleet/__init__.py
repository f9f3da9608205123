"""The drone side: a MAVLink link, a simulated multicopter, one drone's mission, a fleet.

Nothing here imports pymavlink at package import; :mod:`skyquery.fleet.mavlink` and
:mod:`skyquery.fleet.vehicle_sim` do.
"""

from skyquery.fleet.clock import SimClock as SimClock
from skyquery.fleet.physics import (
    Attitude as Attitude,
)
from skyquery.fleet.physics import (
    BatteryState as BatteryState,
)
from skyquery.fleet.physics import (
    GpsFix as GpsFix,
)
from skyquery.fleet.physics import (
    NavItem as NavItem,
)
from skyquery.fleet.physics import (
    SimVehicle as SimVehicle,
)
from skyquery.fleet.physics import (
    VehicleParams as VehicleParams,
)
from skyquery.fleet.physics import (
    VehicleRejectedError as VehicleRejectedError,
)
from skyquery.fleet.physics import (
    WindParams as WindParams,
)
