"""One entry point for every telemetry format, with auto-detection.

The formats, and how each is recognised, are the rows of
:data:`skyquery.flight.telemetry.formats.FORMATS`. ``format="auto"`` decides
from the path and, where the name does not settle it, from the first bytes of
the file; with today's rows:

- a folder, ``.jpg``/``.jpeg``, or JPEG magic bytes: photo EXIF (:mod:`.exif`);
- ``.srt``, or a subtitle cue (``-->``) or a DJI date-time block: DJI SRT;
- ``.gpx``, or ``<gpx`` in the head: GPX;
- a comma header: SkyQuery's CSV when the header has ``t,lon,lat``, the DJI
  flight-log CSV when it has ``Time(seconds)``.

Anything else raises :class:`~skyquery.errors.TelemetryError` naming the
path and what was found there: the first characters of a text file, or, for
binary data, what it is (a DJI binary flight record ``.txt``/``.DAT`` gets what
to convert it to) -- never the raw bytes.
"""

from __future__ import annotations

from pathlib import Path

from skyquery.errors import ParamError, TelemetryError
from skyquery.flight.model import Telemetry
from skyquery.flight.telemetry._common import PathLike, read_head
from skyquery.flight.telemetry.formats import AUTO, FORMATS, format_names, formats_in_words

__all__ = ["detect_format", "read_telemetry"]


def read_telemetry(path: PathLike, format: str = AUTO) -> Telemetry:
    """Read any supported telemetry file (or photo folder) into normalised telemetry.

    Parameters
    ----------
    path : str or path
        A DJI ``.SRT``, a telemetry or DJI flight-log CSV, a ``.gpx``, a JPEG
        or a folder of JPEGs.
    format : str
        ``"auto"`` (detect it, see the module docstring) or a name in
        :data:`~skyquery.flight.telemetry.formats.FORMATS`: ``"srt"``,
        ``"csv"``, ``"gpx"``, ``"exif"``.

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
    if format != AUTO and format not in FORMATS:
        raise ParamError(
            f"telemetry format must be one of {', '.join(format_names())}, got {format!r}"
        )
    p = Path(path)
    if not p.exists():
        raise TelemetryError(f"{p}: expected a telemetry file or photo folder, got a missing path")
    name = detect_format(p) if format == AUTO else format
    return FORMATS[name].reader(p)


def detect_format(path: PathLike) -> str:
    """The format ``read_telemetry(path)`` would use: a name in ``FORMATS`` (``"srt"``, ...).

    Raises :class:`~skyquery.errors.TelemetryError` when the path is none of them.
    """
    p = Path(path)
    rows = tuple(FORMATS.values())
    if p.is_dir():
        for fmt in rows:
            if fmt.folder:
                return fmt.name
    suffix = p.suffix.lower()
    for fmt in rows:
        if suffix in fmt.suffixes:
            return fmt.name
    head = read_head(p)
    for fmt in rows:
        if any(head.startswith(m) for m in fmt.magic):
            return fmt.name
    known = formats_in_words()
    if _is_binary(head):
        raise TelemetryError(f"{p}: expected {known}, found {_binary_kind(p)}")
    text = head.decode("utf-8-sig", errors="replace").replace("\r\n", "\n").replace("\r", "\n")
    for fmt in rows:
        if fmt.sniff is not None and fmt.sniff(text):
            return fmt.name
    first = text.lstrip("\n").split("\n", 1)[0]
    found = f"a {suffix!r} file" if suffix else "a file without an extension"
    start = first[:40].strip()
    found += f" starting with {start!r}" if start else " that is empty"
    raise TelemetryError(f"{p}: expected {known}, found {found}")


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
