"""The table of telemetry formats: one row per format, read by ``read_telemetry`` and the CLI.

A format is a module with a reader (and, where the name does not settle it, a
sniffer) plus one row here::

    TelemetryFormat(
        name="gpx",
        what="a GPX",
        doc="GPX track points (.gpx).",
        reader=read_gpx,
        suffixes=(".gpx",),
        sniff=looks_like_gpx,
    )

:func:`~skyquery.flight.telemetry.read.detect_format` asks the rows in table
order: a folder goes to the row that reads folders, a file name ending in a
row's ``suffixes`` to that row, leading bytes equal to a row's ``magic`` to
that row; then, for text files, each row's ``sniff`` is shown the first 4 KiB
(BOM dropped, line ends turned into LF) and the first that says yes wins. The
``--format`` choices and help of ``skyquery telemetry`` and the error messages
read the same rows. A second row with a taken name or suffix fails at import,
like a second ``@operator`` of one name.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType

from skyquery.errors import ParamError
from skyquery.flight.model import Telemetry
from skyquery.flight.telemetry.csv import looks_like_csv, read_telemetry_csv
from skyquery.flight.telemetry.exif import JPEG_MAGIC, JPEG_SUFFIXES, read_exif
from skyquery.flight.telemetry.gpx import looks_like_gpx, read_gpx
from skyquery.flight.telemetry.srt import looks_like_srt, read_srt

__all__ = [
    "AUTO",
    "FORMATS",
    "TelemetryFormat",
    "format_names",
    "formats_in_words",
    "register_format",
]

#: The ``format`` value that asks :func:`read_telemetry` to detect the format.
AUTO = "auto"

_NAME = re.compile(r"[a-z][a-z0-9_]*")


@dataclasses.dataclass(frozen=True)
class TelemetryFormat:
    """One telemetry format: its name, how to recognise it, and its reader.

    Attributes
    ----------
    name
        What ``--format`` and ``read_telemetry(format=...)`` accept (lower case).
    what
        The format in a message, with its article: ``"a DJI SRT"``.
    doc
        One line for ``--help`` and the docs.
    reader
        ``reader(path) -> Telemetry``.
    suffixes
        File name endings (lower case, with the dot) that settle the format.
    magic
        Leading bytes that settle the format (binary formats).
    sniff
        ``sniff(head) -> bool`` on a text file's first 4 KiB, where the name does not settle it.
    folder
        Whether the format is a folder (the one row that reads folders).
    """

    name: str
    what: str
    doc: str
    reader: Callable[[Path], Telemetry]
    suffixes: tuple[str, ...] = ()
    magic: tuple[bytes, ...] = ()
    sniff: Callable[[str], bool] | None = None
    folder: bool = False

    def __post_init__(self) -> None:
        if not _NAME.fullmatch(self.name) or self.name == AUTO:
            raise ParamError(
                f"expected a telemetry format name in lower case other than {AUTO!r}, "
                f"got {self.name!r}"
            )
        bad = [s for s in self.suffixes if not s.startswith(".") or s != s.lower()]
        if bad:
            raise ParamError(
                f"expected {self.name} suffixes in lower case with the dot, got {', '.join(bad)}"
            )


_TABLE: dict[str, TelemetryFormat] = {}
#: Every telemetry format by name, in table (and detection) order (read-only view).
FORMATS: Mapping[str, TelemetryFormat] = MappingProxyType(_TABLE)


def register_format(fmt: TelemetryFormat) -> TelemetryFormat:
    """Add a row to the table; a taken name, suffix or second folder format fails.

    Raises
    ------
    ParamError
        Another row already has ``fmt``'s name, one of its suffixes, or reads folders.
    """
    for other in _TABLE.values():
        if other.name == fmt.name:
            raise ParamError(f"expected one telemetry format named {fmt.name!r}, found two")
        taken = sorted(set(other.suffixes) & set(fmt.suffixes))
        if taken:
            raise ParamError(
                f"expected each suffix in one telemetry format, got {', '.join(taken)} "
                f"in {other.name} and {fmt.name}"
            )
        if other.folder and fmt.folder:
            raise ParamError(
                f"expected one telemetry format that reads folders, got {other.name} and {fmt.name}"
            )
    _TABLE[fmt.name] = fmt
    return fmt


def format_names() -> tuple[str, ...]:
    """``("auto", ...)``: what ``format`` accepts, auto first, then the table's order."""
    return (AUTO, *_TABLE)


def formats_in_words() -> str:
    """``"a DJI SRT, a telemetry CSV, a GPX or JPEG photos"``, for messages."""
    words = [f.what for f in _TABLE.values()]
    return words[0] if len(words) == 1 else f"{', '.join(words[:-1])} or {words[-1]}"


for _row in (
    TelemetryFormat(
        name="srt",
        what="a DJI SRT",
        doc="DJI subtitle telemetry (.SRT), in the layouts srt.py lists.",
        reader=read_srt,
        suffixes=(".srt",),
        sniff=looks_like_srt,
    ),
    TelemetryFormat(
        name="csv",
        what="a telemetry CSV",
        doc="SkyQuery's CSV (t,lon,lat,alt_m,yaw_deg, ...) or the DJI flight-log CSV.",
        reader=read_telemetry_csv,
        sniff=looks_like_csv,
    ),
    TelemetryFormat(
        name="gpx",
        what="a GPX",
        doc="GPX track points (.gpx).",
        reader=read_gpx,
        suffixes=(".gpx",),
        sniff=looks_like_gpx,
    ),
    TelemetryFormat(
        name="exif",
        what="JPEG photos",
        doc="EXIF GPS and DJI XMP of JPEG photos (a folder of them, or one).",
        reader=read_exif,
        suffixes=JPEG_SUFFIXES,
        magic=(JPEG_MAGIC,),
        folder=True,
    ),
):
    register_format(_row)
