"""Helpers shared by the telemetry readers (private)."""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from skyquery.arrays import FloatArray
from skyquery.errors import ParamError, TelemetryError, TelemetryWarning

PathLike = str | os.PathLike[str]


def read_text(path: PathLike) -> str:
    """The file as text: UTF-8 (a BOM is dropped), CRLF and CR turned into LF.

    Bytes that are not UTF-8 become U+FFFD instead of failing, since DJI files
    sometimes carry stray Latin-1 degree signs.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError as e:
        raise TelemetryError(f"{p}: expected a telemetry file, got a missing path") from e
    except IsADirectoryError as e:
        raise TelemetryError(f"{p}: expected a telemetry file, found a folder") from e
    except OSError as e:
        raise TelemetryError(f"{p}: expected a readable file, got {e.strerror}") from e
    text = raw.decode("utf-8-sig", errors="replace")
    return text.replace("\r\n", "\n").replace("\r", "\n")


def read_head(path: PathLike, size_bytes: int = 4096) -> bytes:
    """The first ``size_bytes`` bytes of a file, for telling formats apart."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return fh.read(size_bytes)
    except OSError as e:
        raise TelemetryError(f"{p}: expected a readable file, got {e.strerror}") from e


def check_finite(name: str, value: float | None, *, allow_none: bool = False) -> None:
    """Raise ParamError unless ``value`` is a finite number (or None when allowed)."""
    if value is None and allow_none:
        return
    if value is None or not math.isfinite(float(value)):
        raise ParamError(f"{name} must be a finite number, got {value!r}")


def relative_altitude(abs_alt_m: FloatArray, ground_alt_m: float | None) -> FloatArray:
    """Heights above take-off from absolute altitudes.

    ``ground_alt_m`` is the take-off point's absolute altitude; None means the
    first finite sample's altitude (exact when the recording starts on the
    ground). All-NaN input gives all-NaN output.
    """
    if ground_alt_m is None:
        finite = abs_alt_m[np.isfinite(abs_alt_m)]
        if len(finite) == 0:
            return np.full(abs_alt_m.shape, np.nan)
        ground_alt_m = float(finite[0])
    return abs_alt_m - float(ground_alt_m)


def wrap_deg(a: npt.ArrayLike) -> FloatArray:
    """Angles in degrees wrapped to ``[0, 360)``; NaN stays NaN."""
    out = np.mod(np.asarray(a, dtype=np.float64), 360.0)
    # np.mod can return exactly 360.0 for tiny negative inputs.
    return np.where(out >= 360.0, 0.0, out)


def list_items(items: Sequence[object], limit: int = 10) -> str:
    """``1, 2, 3`` or ``1, 2, ... (25 in all)`` for messages."""
    shown = ", ".join(str(i) for i in items[:limit])
    if len(items) > limit:
        shown += f", ... ({len(items)} in all)"
    return shown


def warn(message: str) -> None:
    """Emit a :class:`TelemetryWarning` pointing at the caller of the reader."""
    warnings.warn(message, TelemetryWarning, stacklevel=3)
