"""GPX tracks (read with gpxpy): one sample per track point.

Every track point of every segment of every track is a sample; routes and
waypoints are not flight paths and are ignored. GPX times are UTC by the
standard; a time without a zone is read as UTC too. Points without a time
cannot be placed on the clock: they are skipped with a
:class:`~skyquery.errors.TelemetryWarning`, and a file with no timed point
raises :class:`~skyquery.errors.TelemetryError`.

``ele`` is an absolute altitude (metres above sea level or the ellipsoid), so
``alt_m = ele - ground_alt_m``; by default ``ground_alt_m`` is the first
point's ``ele``, which is right when the track starts at take-off. Pass the
take-off altitude when it does not. The raw ``ele`` is kept as
``abs_alt_m``. A GPX 1.0 ``<course>`` (degrees true) becomes ``yaw_deg``,
since it is the only heading GPX has; ``<speed>`` becomes ``speed_mps``.
"""

from __future__ import annotations

import datetime as dt

import gpxpy
import gpxpy.gpx
import numpy as np

from skyquery.errors import TelemetryError
from skyquery.flight.model import Telemetry
from skyquery.flight.telemetry._common import (
    PathLike,
    check_finite,
    list_items,
    read_text,
    relative_altitude,
    warn,
    wrap_deg,
)

__all__ = ["looks_like_gpx", "read_gpx"]

_NAN = float("nan")


def looks_like_gpx(head: str) -> bool:
    """True when a file's first characters are GPX: ``<gpx`` in its first 1000."""
    return "<gpx" in head[:1000]


def read_gpx(path: PathLike, *, ground_alt_m: float | None = None) -> Telemetry:
    """Read the track points of a GPX file.

    Parameters
    ----------
    path : str or path
        The ``.gpx`` file.
    ground_alt_m : float, optional
        Absolute altitude of the take-off point; default: the first point's ``ele``.

    Returns
    -------
    Telemetry
        ``alt_m`` relative to ``ground_alt_m``; extras ``abs_alt_m`` and, when
        present, ``speed_mps``.

    Examples
    --------
    >>> tel = read_gpx("flight.gpx", ground_alt_m=182.0)  # doctest: +SKIP
    """
    check_finite("ground_alt_m", ground_alt_m, allow_none=True)
    source = str(path)
    try:
        gpx = gpxpy.parse(read_text(path))
    except gpxpy.gpx.GPXException as e:
        raise TelemetryError(f"{source}: expected GPX XML, found a parse error: {e}") from e

    t: list[float] = []
    lon: list[float] = []
    lat: list[float] = []
    ele: list[float] = []
    course: list[float] = []
    speed: list[float] = []
    untimed: list[int] = []
    n_points = 0
    for track in gpx.tracks:
        for segment in track.segments:
            for p in segment.points:
                n_points += 1
                if p.time is None:
                    untimed.append(n_points)
                    continue
                # A naive time is UTC by the GPX standard.
                when = p.time if p.time.tzinfo is not None else p.time.replace(tzinfo=dt.UTC)
                t.append(when.timestamp())
                lon.append(float(p.longitude))
                lat.append(float(p.latitude))
                ele.append(_nan_if_none(p.elevation))
                course.append(_nan_if_none(getattr(p, "course", None)))
                speed.append(_nan_if_none(p.speed))
    if not t:
        what = f"{n_points} track points without a time" if n_points else "no track points"
        raise TelemetryError(f"{source}: expected GPX track points with times, found {what}")
    if untimed:
        warn(
            f"{source}: skipped {len(untimed)} of {n_points} GPX track points without a time "
            f"(points {list_items(untimed)})"
        )
    abs_alt = np.array(ele, dtype=np.float64)
    extra = {"abs_alt_m": abs_alt}
    speed_a = np.array(speed, dtype=np.float64)
    if np.any(np.isfinite(speed_a)):
        extra["speed_mps"] = speed_a
    return Telemetry.from_columns(
        t=t,
        lon=lon,
        lat=lat,
        alt_m=relative_altitude(abs_alt, ground_alt_m),
        yaw_deg=wrap_deg(course),
        extra=extra,
        source=source,
    )


def _nan_if_none(x: float | None) -> float:
    return _NAN if x is None else float(x)
