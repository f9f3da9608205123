"""Every exception SkyQuery raises on purpose.

All of them derive from :class:`SkyQueryError`. Each leaf also inherits the
builtin it most resembles, so ``except ValueError`` in user code keeps working.
The CLI turns any :class:`SkyQueryError` into one ``error: ...`` line and exit
code 2; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class SkyQueryError(Exception):
    """Base class of every deliberate SkyQuery error (a user or input fault)."""


class ParamError(SkyQueryError, ValueError):
    """A parameter bundle or function argument has an invalid value."""


class GeoError(SkyQueryError, ValueError):
    """A coordinate, CRS, grid or camera model is invalid."""


class RasterError(SkyQueryError, ValueError):
    """A raster or vector layer cannot be read or placed on the grid."""


class TelemetryError(SkyQueryError, ValueError):
    """A telemetry file is malformed, truncated or of an unknown format."""


class TelemetryCoverageError(TelemetryError):
    """Telemetry does not cover the time span it is asked to describe."""


class VideoError(SkyQueryError, ValueError):
    """A video or image folder is missing, unreadable or corrupt."""


class FlightFormatError(SkyQueryError, ValueError):
    """A flight directory or flight.json does not follow the flight format."""


class StoreError(SkyQueryError, RuntimeError):
    """The store cannot complete an operation."""


class FlightConflictError(StoreError):
    """A flight id already exists in the store with different content."""


class NotFoundError(SkyQueryError, KeyError):
    """A named thing (flight, region, model) does not exist."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class RoutingError(SkyQueryError, ValueError):
    """A routing problem is invalid or an instance file is malformed."""
