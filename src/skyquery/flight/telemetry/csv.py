"""Telemetry CSV: SkyQuery's own normalised format, and the DJI flight-log CSV.

SkyQuery's format (what ``skyquery telemetry`` prints and ``telemetry.csv`` in
a flight directory holds) has the header ``t,lon,lat,alt_m,yaw_deg`` and then
any numeric extra columns (``pitch_deg``, ``speed_mps``, ...). ``t`` is Unix
seconds (UTC), ``alt_m`` metres above take-off, ``yaw_deg`` degrees clockwise
from north. An empty cell is NaN (unknown); ``t``, ``lon`` and ``lat`` must be
present on every row. Rows are sorted by time on reading.

The DJI flight-log CSV (``Id,Time(seconds),Time(text),Latitude,Longitude``)
carries seconds since the log started and a position, nothing else. Its
``t`` is therefore relative (``Telemetry.clock == "relative"``;
:func:`skyquery.flight.telemetry.clock.resolve_clock` anchors it), and
``alt_m`` and ``yaw_deg`` are NaN: the log has no altitude, and guessing one
would put cameras at a wrong height silently.
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from pathlib import Path
from typing import IO

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from skyquery.errors import TelemetryError
from skyquery.flight.model import CORE_COLUMNS, Telemetry
from skyquery.flight.telemetry._common import FloatArray, PathLike, read_head, read_text

__all__ = [
    "DJI_LOG_COLUMNS",
    "looks_like_csv",
    "read_csv",
    "read_dji_log_csv",
    "read_telemetry_csv",
    "write_csv",
]

#: The columns a DJI flight-log CSV must have.
DJI_LOG_COLUMNS: tuple[str, ...] = ("Time(seconds)", "Latitude", "Longitude")

_FORMATS = {"t": "%.6f", "lon": "%.8f", "lat": "%.8f"}
_DEFAULT_FORMAT = "%.10g"


def looks_like_csv(head: str) -> bool:
    """True when a file's first line is the header of either CSV this module reads."""
    names = set(_first_line_names(head))
    return {"t", "lon", "lat"} <= names or set(DJI_LOG_COLUMNS) <= names


def read_telemetry_csv(path: PathLike) -> Telemetry:
    """Read either telemetry CSV, told apart by the header.

    A header with ``Time(seconds),Latitude,Longitude`` and no ``t`` is the DJI
    flight log (:func:`read_dji_log_csv`); anything else is SkyQuery's CSV
    (:func:`read_csv`), whose errors then say what its header lacks.

    Examples
    --------
    >>> tel = read_telemetry_csv("DJIFlightRecord_2023-05-21.csv")  # doctest: +SKIP
    """
    p = Path(path)
    if p.is_dir():
        raise TelemetryError(f"{p}: expected a CSV file, found a folder")
    head = read_head(p).decode("utf-8-sig", errors="replace")
    names = set(_first_line_names(head))
    if set(DJI_LOG_COLUMNS) <= names and "t" not in names:
        return read_dji_log_csv(p)
    return read_csv(p)


def read_csv(path: PathLike) -> Telemetry:
    """Read SkyQuery's telemetry CSV.

    Parameters
    ----------
    path : str or path
        A CSV whose header starts with ``t,lon,lat,alt_m,yaw_deg``.

    Returns
    -------
    Telemetry
        Extra columns become ``Telemetry.extra`` in file order.

    Examples
    --------
    >>> tel = read_csv("telemetry.csv")  # doctest: +SKIP
    """
    source = str(path)
    header, cols = _read_numeric(source, read_text(path))
    missing = [c for c in CORE_COLUMNS if c not in cols]
    if missing:
        raise TelemetryError(
            f"{source}: expected a header with {','.join(CORE_COLUMNS)}, "
            f"found {','.join(header)} (missing {', '.join(missing)})"
        )
    for name in ("t", "lon", "lat"):
        _require_finite(source, name, cols[name])
    extra = {k: v for k, v in cols.items() if k not in CORE_COLUMNS}
    return Telemetry.from_columns(
        t=cols["t"],
        lon=cols["lon"],
        lat=cols["lat"],
        alt_m=cols["alt_m"],
        yaw_deg=cols["yaw_deg"],
        extra=extra,
        source=source,
    )


def read_dji_log_csv(path: PathLike) -> Telemetry:
    """Read a DJI flight-log CSV (``Id,Time(seconds),Time(text),Latitude,Longitude``).

    ``t`` is seconds since the log started (a relative clock); ``alt_m`` and ``yaw_deg`` are NaN
    (the format has neither). Non-numeric columns such as ``Time(text)`` are
    ignored.
    """
    source = str(path)
    text = read_text(path)
    header = _header(source, text)
    missing = [c for c in DJI_LOG_COLUMNS if c not in header]
    if missing:
        raise TelemetryError(
            f"{source}: expected a DJI flight log with columns {', '.join(DJI_LOG_COLUMNS)}, "
            f"found {','.join(header)}"
        )
    _, cols = _read_numeric(source, text, only=DJI_LOG_COLUMNS)
    for name in DJI_LOG_COLUMNS:
        _require_finite(source, name, cols[name])
    t = cols["Time(seconds)"]
    return Telemetry.from_columns(
        t=t,
        lon=cols["Longitude"],
        lat=cols["Latitude"],
        alt_m=np.full(t.shape, np.nan),
        source=source,
        clock="relative",
    )


def write_csv(telemetry: Telemetry, dest: PathLike | IO[str]) -> None:
    """Write ``telemetry`` in SkyQuery's CSV format (the inverse of :func:`read_csv`).

    ``t`` gets 6 decimals (microseconds), ``lon``/``lat`` 8 (about a
    millimetre), every other column 10 significant digits; NaN is an empty cell.

    Parameters
    ----------
    telemetry : Telemetry
        The samples to write.
    dest : str, path or text stream
        Where to write; a path is created or overwritten.
    """
    names = [*CORE_COLUMNS, *telemetry.extra]
    for name in telemetry.extra:
        if not name or any(c in name for c in ',"\n\r'):
            raise TelemetryError(
                f"telemetry column names must be non-empty without commas, quotes or "
                f"line breaks, got {name!r}"
            )
    cols = [getattr(telemetry, n) for n in CORE_COLUMNS] + list(telemetry.extra.values())
    cells = [
        _format_column(col, _FORMATS.get(n, _DEFAULT_FORMAT))
        for n, col in zip(names, cols, strict=True)
    ]
    lines = [",".join(names)]
    if len(telemetry):
        rows = cells[0]
        for c in cells[1:]:
            rows = np.char.add(np.char.add(rows, ","), c)
        lines.extend(rows.tolist())
    text = "\n".join(lines) + "\n"
    if isinstance(dest, str | os.PathLike):
        Path(dest).write_text(text, encoding="utf-8")
    else:
        dest.write(text)


def _format_column(col: FloatArray, fmt: str) -> np.ndarray:
    s = np.char.mod(fmt, col)
    return np.where(np.isfinite(col), s, "")


def _first_line_names(text: str) -> list[str]:
    """The comma-separated names on the first non-empty line (CR and spaces stripped)."""
    first = text.lstrip("\r\n").split("\n", 1)[0]
    return [h.strip() for h in first.split(",")]


def _header(source: str, text: str) -> list[str]:
    first = text.lstrip("\n").split("\n", 1)[0]
    if not first.strip():
        raise TelemetryError(f"{source}: expected a CSV header line, found an empty file")
    return [h.strip() for h in first.split(",")]


def _read_numeric(
    source: str, text: str, only: Sequence[str] | None = None
) -> tuple[list[str], dict[str, FloatArray]]:
    header = _header(source, text)
    dupes = sorted({h for h in header if header.count(h) > 1})
    if dupes:
        raise TelemetryError(
            f"{source}: expected unique CSV column names, found {', '.join(dupes)} twice"
        )
    wanted = list(only) if only is not None else header
    try:
        table = pacsv.read_csv(
            io.BytesIO(text.lstrip("\n").encode("utf-8")),
            parse_options=pacsv.ParseOptions(newlines_in_values=False),
            convert_options=pacsv.ConvertOptions(
                column_types={h: pa.float64() for h in wanted},
                include_columns=wanted,
                null_values=[""],
                strings_can_be_null=True,
            ),
        )
    except pa.ArrowInvalid as e:
        raise TelemetryError(f"{source}: expected a CSV of numbers, {e}") from e
    cols = {
        h: np.asarray(table.column(h).to_numpy(zero_copy_only=False), dtype=np.float64)
        for h in wanted
    }
    return header, cols


def _require_finite(source: str, name: str, col: FloatArray) -> None:
    bad = np.flatnonzero(~np.isfinite(col))
    if len(bad):
        raise TelemetryError(
            f"{source}: expected a number in column {name!r} on every row, "
            f"found none on line {int(bad[0]) + 2}"
        )
