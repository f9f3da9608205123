"""One entry point for every telemetry format, with auto-detection.

``format="auto"`` decides from the path and, where the name does not settle
it, from the first bytes of the file:

- a folder, ``.jpg``/``.jpeg``, or JPEG magic bytes: photo EXIF (:mod:`.exif`);
- ``.srt``, or a subtitle cue (``-->``) or a DJI date-time block: DJI SRT;
- ``.gpx``, or ``<gpx`` in the head: GPX;
- ``.csv``/``.txt`` or a comma header: SkyQuery's CSV when the header has
  ``t,lon,lat``, the DJI flight-log CSV when it has ``Time(seconds)``.

Anything else raises :class:`~skyquery.errors.TelemetryError` naming the
path and what was found there: the first characters of a text file, or, for
binary data, what it is (a DJI binary flight record ``.txt``/``.DAT`` gets what
to convert it to) -- never the raw bytes.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Literal

from skyquery.errors import ParamError, TelemetryError
from skyquery.flight.model import Telemetry
from skyquery.flight.telemetry._common import PathLike
from skyquery.flight.telemetry.csv import DJI_LOG_COLUMNS, read_csv, read_dji_log_csv
from skyquery.flight.telemetry.exif import JPEG_SUFFIXES, read_exif
from skyquery.flight.telemetry.gpx import read_gpx
from skyquery.flight.telemetry.srt import read_srt

__all__ = ["TELEMETRY_FORMATS", "TelemetryFormat", "detect_format", "read_telemetry"]

TelemetryFormat = Literal["auto", "srt", "csv", "gpx", "exif"]

#: The values ``read_telemetry`` accepts for ``format``.
TELEMETRY_FORMATS: tuple[str, ...] = ("auto", "srt", "csv", "gpx", "exif")

_SNIFF_BYTES = 4096
_KNOWN = "a DJI SRT, a telemetry CSV, a GPX or JPEG photos"
_SRT_HEAD = re.compile(
    r"^\s*\d+\s*\n\s*(\d+:\d{2}:\d{2}[,.]\d+\s*-->|\d{4}[-.]\d{1,2}[-.]\d{1,2} )"
)


def read_telemetry(path: PathLike, format: str = "auto") -> Telemetry:
    """Read any supported telemetry file (or photo folder) into normalised telemetry.

    Parameters
    ----------
    path : str or path
        A DJI ``.SRT``, a telemetry or DJI flight-log CSV, a ``.gpx``, a JPEG
        or a folder of JPEGs.
    format : {"auto", "srt", "csv", "gpx", "exif"}
        ``"auto"`` detects the format (see the module docstring).

    Returns
    -------
    Telemetry
        ``t`` Unix seconds (UTC), ``alt_m`` above take-off, ``yaw_deg``
        clockwise from north or NaN; each reader documents its choices.

    Examples
    --------
    >>> tel = read_telemetry("DJI_0001.SRT")  # doctest: +SKIP
    >>> tel = read_telemetry("photos/", format="exif")  # doctest: +SKIP
    """
    if format not in TELEMETRY_FORMATS:
        raise ParamError(
            f"telemetry format must be one of {', '.join(TELEMETRY_FORMATS)}, got {format!r}"
        )
    p = Path(path)
    if not p.exists():
        raise TelemetryError(f"{p}: expected a telemetry file or photo folder, got a missing path")
    kind = detect_format(p) if format == "auto" else format
    if kind == "srt":
        return read_srt(p)
    if kind == "gpx":
        return read_gpx(p)
    if kind == "exif":
        return read_exif(p)
    if p.is_dir():
        raise TelemetryError(f"{p}: expected a {kind.upper()} file, found a folder")
    if _is_dji_log(p):
        return read_dji_log_csv(p)
    return read_csv(p)


def detect_format(path: PathLike) -> str:
    """The format ``read_telemetry(path)`` would use: ``"srt"``, ``"csv"``, ``"gpx"`` or ``"exif"``.

    Raises :class:`~skyquery.errors.TelemetryError` when the path is none of them.
    """
    p = Path(path)
    if p.is_dir():
        return "exif"
    suffix = p.suffix.lower()
    if suffix in JPEG_SUFFIXES:
        return "exif"
    if suffix == ".srt":
        return "srt"
    if suffix == ".gpx":
        return "gpx"
    head = _head(p)
    if head.startswith(b"\xff\xd8\xff"):
        return "exif"
    if _is_binary(head):
        raise TelemetryError(f"{p}: expected {_KNOWN}, found {_binary_kind(p)}")
    text = head.decode("utf-8-sig", errors="replace").replace("\r\n", "\n").replace("\r", "\n")
    if "<gpx" in text[:1000]:
        return "gpx"
    if _SRT_HEAD.match(text):
        return "srt"
    first = text.lstrip("\n").split("\n", 1)[0]
    names = [h.strip() for h in first.split(",")]
    if {"t", "lon", "lat"} <= set(names) or set(DJI_LOG_COLUMNS) <= set(names):
        return "csv"
    found = f"a {suffix!r} file" if suffix else "a file without an extension"
    start = first[:40].strip()
    found += f" starting with {start!r}" if start else " that is empty"
    raise TelemetryError(f"{p}: expected {_KNOWN}, found {found}")


def _is_binary(head: bytes) -> bool:
    """True for bytes no text telemetry holds: a NUL, or mostly control bytes."""
    if not head:
        return False
    if b"\0" in head:
        return True
    control = sum(1 for b in head if b < 32 and b not in (9, 10, 13))
    return control > len(head) // 10


def _binary_kind(p: Path) -> str:
    """What a binary file is, in words, with what to do about it."""
    if p.name.lower().startswith("djiflightrecord") or p.suffix.lower() in (".txt", ".dat"):
        return (
            "a DJI binary flight record, which SkyQuery cannot read: convert it with a "
            "flight-log tool (DatCon for .DAT, djiparsetxt or an online log viewer for .txt) "
            "to a CSV with the columns t,lon,lat,alt_m,yaw_deg"
        )
    what = f"a {p.suffix!r} file" if p.suffix else "a file without an extension"
    return f"{what} of binary data"


def _head(p: Path) -> bytes:
    try:
        with p.open("rb") as fh:
            return fh.read(_SNIFF_BYTES)
    except OSError as e:
        raise TelemetryError(f"{p}: expected a readable file, got {e.strerror}") from e


def _is_dji_log(p: Path) -> bool:
    first = _head(p).decode("utf-8-sig", errors="replace").lstrip("\r\n").split("\n", 1)[0]
    names = {h.strip() for h in first.split(",")}
    return set(DJI_LOG_COLUMNS) <= names and "t" not in names
