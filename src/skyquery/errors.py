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


class ProgramError(SkyQueryError):
    """A fault in a DSL program, located at ``source_name:line:col``.

    ``str()`` gives ``file:line:col: message``, then the source line and a caret under
    column ``col``, then ``hint: ...`` when there is a hint. ``line``/``col`` are 1-based;
    ``line == 0`` means the fault has no position (the caret lines are left out).
    """

    def __init__(
        self,
        message: str,
        *,
        source_name: str,
        line: int,
        col: int,
        source_line: str = "",
        hint: str | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.source_name = source_name
        self.line = line
        self.col = col
        self.source_line = source_line
        self.hint = hint

    def __str__(self) -> str:
        where = f"{self.source_name}:{self.line}:{self.col}" if self.line else self.source_name
        parts = [f"{where}: {self.message}"]
        if self.line:
            text = self.source_line.rstrip("\r\n")
            # Copy tabs so that the caret lines up however the terminal expands them.
            pad = "".join("\t" if c == "\t" else " " for c in text[: max(self.col - 1, 0)])
            parts += [f"  {text}", f"  {pad}^"]
        if self.hint:
            parts.append(f"hint: {self.hint}")
        return "\n".join(parts)


class ProgramSyntaxError(ProgramError, SyntaxError):
    """A DSL program does not follow the grammar (bad token, unclosed paren, ...)."""

    def __init__(
        self,
        message: str,
        *,
        source_name: str,
        line: int,
        col: int,
        source_line: str = "",
        hint: str | None = None,
    ) -> None:
        super().__init__(
            message,
            source_name=source_name,
            line=line,
            col=col,
            source_line=source_line,
            hint=hint,
        )
        # Keep the builtin SyntaxError's fields meaningful for code that reads them.
        self.msg = message
        self.filename = source_name
        self.lineno = line
        self.offset = col
        self.text = source_line


class ProgramNameError(ProgramError, NameError):
    """A DSL program uses a dataframe name that no earlier statement defines."""


class TelemetryWarning(UserWarning):
    """Part of a telemetry input was unusable and was skipped; the rest was read."""


class TrackFormatError(SkyQueryError, ValueError):
    """A MOTChallenge detection or track file is malformed."""


class ProgramTypeError(ProgramError, TypeError):
    """A DSL program passes an operator the wrong operand type or number of arguments."""


class ProgramFileError(ProgramError, FileNotFoundError):
    """A DSL program imports a file that does not exist."""


class ParkingDataError(SkyQueryError, ValueError):
    """Parking occupancy files are missing or not in the expected format."""
