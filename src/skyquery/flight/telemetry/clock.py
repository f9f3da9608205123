"""Putting a telemetry file's clock on Unix time when the file itself has no date.

Some telemetry counts seconds from the start of the recording instead of
carrying dates: DJI SRT files of the Phantom 4 and Mavic Mini families (only
cue lines) and the DJI geotag flight-log CSV (``Time(seconds)``). Their
readers mark the result ``Telemetry.clock == "relative"``; :func:`resolve_clock`
then looks for the recording's start, first match wins:

1. ``start_t`` given by the caller (the CLI's ``--start``, see :func:`parse_start`);
2. the video's creation time in its container metadata
   (:func:`skyquery.flight.video.creation_time_s`): the video given by the
   caller, else the file's sibling video (same stem, ``.MP4``/``.MOV``/...);
3. a date and time in the file's name, or the sibling video's name:
   ``DJI_20230521143015_0001.SRT`` (DJI's camera names since 2022),
   ``DJIFlightRecord_2015-12-29_[19-05-48].csv`` (DJI GO flight logs),
   ``2023-05-21_14-30-15.srt``.

A name carries the camera's local time with no zone, so it is read as UTC
unless ``utc_offset_s`` (local minus UTC) says otherwise, like an SRT's own
date lines. When no source gives a start, the telemetry stays relative; the
caller says so (the CLI prints one ``warning:`` line).

Only times from 2000-01-01 to 2100-01-01 UTC count as a start: container
metadata of 0 (1904 or 1970, what many encoders write for "unknown") is
ignored, and a ``--start`` outside the range is a
:class:`~skyquery.errors.ParamError`.
"""

from __future__ import annotations

import calendar
import math
import re
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from skyquery.errors import ParamError
from skyquery.flight.model import Telemetry
from skyquery.flight.telemetry._common import PathLike

__all__ = [
    "VIDEO_SUFFIXES",
    "ClockStart",
    "date_from_name",
    "find_start",
    "parse_start",
    "relative_clock_message",
    "resolve_clock",
]

#: The plausible range of a recording's start, Unix seconds (2000-01-01, 2100-01-01).
START_RANGE_T: tuple[float, float] = (946684800.0, 4102444800.0)

#: Video suffixes a sibling video may have (compared case-insensitively).
VIDEO_SUFFIXES: tuple[str, ...] = (".mp4", ".mov", ".avi", ".mkv")

# 14 digits (YYYYMMDDhhmmss) not inside a longer run of digits, or a dashed
# date and time with any of "_", "T", " ", "[" between and "-", "_", ":" inside.
_NAME_DATES = (
    re.compile(r"(?<!\d)(\d{4})(\d{2})(\d{2})(\d{2})(\d{2})(\d{2})(?!\d)"),
    re.compile(r"(?<!\d)(\d{4})-(\d{2})-(\d{2})[_T \[]+\[?(\d{2})[-_:](\d{2})[-_:](\d{2})(?!\d)"),
)


@dataclass(frozen=True)
class ClockStart:
    """A recording's start and where it came from.

    Parameters
    ----------
    start_t : float
        Unix time (UTC seconds) of the recording's ``t = 0``.
    origin : str
        For messages: ``"--start"``, ``"creation time of VIDEO"`` or ``"file name NAME"``.
    """

    start_t: float
    origin: str


def parse_start(value: str | float, option: str = "--start") -> float:
    """A start time given as ISO 8601 or Unix seconds, in Unix seconds (UTC).

    An ISO time without a zone is UTC. ``option`` names the value in messages.

    Raises
    ------
    ParamError
        Neither form, or a time outside 2000-01-01 .. 2100-01-01.

    Examples
    --------
    >>> parse_start("2023-05-21T14:30:15Z"), parse_start("1684679415")
    (1684679415.0, 1684679415.0)
    """
    text = str(value).strip()
    try:
        t = float(text)
    except ValueError:
        try:
            when = datetime.fromisoformat(text)
        except ValueError:
            raise ParamError(
                f"expected {option} as ISO 8601 (2023-05-21T14:30:15Z) or Unix seconds, "
                f"got {text!r}"
            ) from None
        if when.tzinfo is None:
            when = when.replace(tzinfo=UTC)
        t = when.timestamp()
    lo, hi = START_RANGE_T
    if not (math.isfinite(t) and lo <= t < hi):
        raise ParamError(
            f"expected {option} between 2000-01-01 and 2100-01-01 (Unix {lo:.0f} to {hi:.0f}), "
            f"got {text!r}"
        )
    return t


def date_from_name(path: PathLike, utc_offset_s: float = 0.0) -> float | None:
    """The date and time in a file's name, in Unix seconds, or None (see the module docstring).

    Examples
    --------
    >>> date_from_name("DJI_20230521143015_0001.SRT")
    1684679415.0
    >>> date_from_name("DJI_0001.SRT") is None
    True
    """
    name = Path(path).name
    for pattern in _NAME_DATES:
        for m in pattern.finditer(name):
            y, mo, d, h, mi, s = (int(g) for g in m.groups())
            if not (1 <= mo <= 12 and 1 <= d <= 31 and h < 24 and mi < 60 and s < 60):
                continue
            t = calendar.timegm((y, mo, d, h, mi, s, 0, 0, 0)) - float(utc_offset_s)
            if START_RANGE_T[0] <= t < START_RANGE_T[1]:
                return float(t)
    return None


def find_start(
    path: PathLike,
    *,
    start_t: str | float | None = None,
    video: PathLike | None = None,
    utc_offset_s: float = 0.0,
) -> ClockStart | None:
    """The recording's start for the telemetry file ``path``, or None (module docstring order)."""
    if start_t is not None:
        return ClockStart(parse_start(start_t), "--start")
    from skyquery.flight.video import creation_time_s  # PyAV: only when a video is looked at

    p = Path(path)
    videos = [Path(video)] if video is not None else _sibling_videos(p)
    lo, hi = START_RANGE_T
    for v in videos:
        ct = creation_time_s(v)
        if ct is not None and lo <= ct < hi:
            return ClockStart(ct, f"creation time of {v}")
    for named in (p, *videos):
        t = date_from_name(named, utc_offset_s)
        if t is not None:
            return ClockStart(t, f"file name {named.name}")
    return None


def resolve_clock(
    telemetry: Telemetry,
    path: PathLike,
    *,
    start_t: str | float | None = None,
    video: PathLike | None = None,
    utc_offset_s: float = 0.0,
) -> Telemetry:
    """Put a relative clock on Unix time from the first source that gives a start.

    Telemetry that is already absolute comes back as it is, unless ``start_t``
    is given: that is a :class:`~skyquery.errors.ParamError`, since the file's
    own dates and the option would disagree about which to trust. Relative
    telemetry with no start found comes back relative.

    Parameters
    ----------
    telemetry : Telemetry
        What a reader returned for ``path``.
    path : str or path
        The telemetry file (its name and its sibling video are sources).
    start_t : float or str, optional
        The start, as :func:`parse_start` takes it (overrides every other source).
    video : str or path, optional
        The video recorded with the telemetry (else a sibling video is looked for).
    utc_offset_s : float
        The camera clock's offset from UTC (local minus UTC), for dates in names.
    """
    if telemetry.clock == "absolute":
        if start_t is not None:
            raise ParamError(
                f"expected --start only for telemetry without dates, got {path}, "
                "whose own dates already give Unix time"
            )
        return telemetry
    found = find_start(path, start_t=start_t, video=video, utc_offset_s=utc_offset_s)
    return telemetry if found is None else telemetry.anchored(found.start_t)


def relative_clock_message(telemetry: Telemetry) -> str:
    """One line saying that ``telemetry``'s ``t`` is relative, and how to fix that."""
    where = telemetry.source or "telemetry"
    return (
        f"{where}: expected a date in the file, its name or the creation time of its video, "
        "got none, so t is seconds since the recording started, not Unix time "
        "(give --start with ISO 8601 or Unix seconds)"
    )


def _sibling_videos(p: Path) -> list[Path]:
    """Videos beside ``p`` with its stem (``DJI_0001.SRT`` -> ``DJI_0001.MP4``), by name."""
    if not p.parent.is_dir():
        return []
    return sorted(
        q
        for q in p.parent.iterdir()
        if q.stem == p.stem and q.suffix.lower() in VIDEO_SUFFIXES and q.is_file()
    )
