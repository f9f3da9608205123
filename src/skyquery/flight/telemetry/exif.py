"""Photo sets: one telemetry sample per geotagged JPEG, from its EXIF and DJI XMP.

Time
    ``DateTimeOriginal`` (else ``DateTime``) plus ``SubSecTimeOriginal`` when
    present. EXIF times are the camera's local clock: ``OffsetTimeOriginal``
    gives the zone when the camera wrote it; otherwise the time is read as UTC
    shifted by ``utc_offset_s`` (local minus UTC, default 0).
Position
    ``GPSLatitude``/``GPSLongitude`` with their N/S and E/W refs.
Altitude
    DJI's XMP ``RelativeAltitude`` (height above take-off) when present.
    Otherwise ``alt_m = GPSAltitude - ground_alt_m`` (sign from
    ``GPSAltitudeRef``), with ``ground_alt_m = 0`` by default: DJI cameras of
    the Inspire 1 era write the height above take-off there (the Toledo set
    says 119.5 m while flying about 120 m up). Cameras that write the altitude
    above sea level need the take-off altitude passed in. Unlike a track, the
    first photo of a survey is rarely on the ground, so "first sample is the
    ground" is not used here. The raw value is kept as ``gps_alt_m``.
Heading
    ``yaw_deg`` is DJI's XMP ``FlightYawDegree`` when present, else
    ``GPSImgDirection``, else ``GPSTrack`` (the direction of travel, which for
    a survey line is the heading), each wrapped to ``[0, 360)``; NaN without
    any. XMP gimbal and aircraft angles become ``gimbal_yaw_deg``,
    ``gimbal_pitch_deg``, ``gimbal_roll_deg``, ``pitch_deg`` and ``roll_deg``.

Photos without a GPS position or a time are skipped with a
:class:`~skyquery.errors.TelemetryWarning` naming them, and so is a photo
whose time repeats an earlier one's; no usable photo raises
:class:`~skyquery.errors.TelemetryError`.
"""

from __future__ import annotations

import calendar
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import ExifTags, Image, UnidentifiedImageError

from skyquery.errors import TelemetryError
from skyquery.flight.model import Telemetry
from skyquery.flight.telemetry._common import (
    PathLike,
    check_finite,
    list_items,
    warn,
    wrap_deg,
)

__all__ = ["JPEG_MAGIC", "JPEG_SUFFIXES", "PhotoTelemetry", "read_exif", "read_photos"]

#: File name endings (lower case) read as photos.
JPEG_SUFFIXES: tuple[str, ...] = (".jpg", ".jpeg")
#: The first bytes of every JPEG (SOI and the first marker's 0xFF).
JPEG_MAGIC = b"\xff\xd8\xff"

_NAN = float("nan")

# EXIF tag numbers (Pillow names them in ExifTags; numbers keep mypy simple).
_DATETIME = 0x0132
_DATETIME_ORIGINAL = 0x9003
_OFFSET_TIME_ORIGINAL = 0x9011
_SUBSEC_TIME_ORIGINAL = 0x9291
_EXPOSURE_TIME = 0x829A
_FNUMBER = 0x829D
_ISO = 0x8827
_GPS_LAT_REF, _GPS_LAT, _GPS_LON_REF, _GPS_LON = 1, 2, 3, 4
_GPS_ALT_REF, _GPS_ALT = 5, 6
_GPS_TRACK, _GPS_IMG_DIRECTION = 15, 17

#: DJI XMP (``drone-dji:``) fields -> column names.
_XMP_COLUMNS: Mapping[str, str] = {
    "RelativeAltitude": "rel_alt_m",
    "AbsoluteAltitude": "abs_alt_m",
    "FlightYawDegree": "flight_yaw_deg",
    "FlightPitchDegree": "pitch_deg",
    "FlightRollDegree": "roll_deg",
    "GimbalYawDegree": "gimbal_yaw_deg",
    "GimbalPitchDegree": "gimbal_pitch_deg",
    "GimbalRollDegree": "gimbal_roll_deg",
}
_XMP_ATTR = re.compile(r'drone-dji:(\w+)\s*=\s*"([^"]*)"')
_XMP_ELEM = re.compile(r"<drone-dji:(\w+)>([^<]*)</drone-dji:\1>")
_EXIF_DATE = re.compile(r"(\d{4}):(\d{2}):(\d{2})[ T](\d{2}):(\d{2}):(\d{2})")
_OFFSET = re.compile(r"([+-])(\d{2}):?(\d{2})")

_EXTRA_ORDER = (
    "abs_alt_m",
    "gps_alt_m",
    "pitch_deg",
    "roll_deg",
    "gimbal_yaw_deg",
    "gimbal_pitch_deg",
    "gimbal_roll_deg",
    "gps_track_deg",
    "gps_img_direction_deg",
    "iso",
    "shutter_s",
    "fnum",
)


@dataclass(frozen=True)
class PhotoTelemetry:
    """Telemetry of a photo set, one row per photo, with the photos' file names.

    Parameters
    ----------
    telemetry : Telemetry
        One sample per usable photo, sorted by time.
    files : tuple of str
        ``files[i]`` is the file name (no folder) of ``telemetry`` row ``i``.
    """

    telemetry: Telemetry
    files: tuple[str, ...]

    def __post_init__(self) -> None:
        if len(self.files) != len(self.telemetry):
            raise TelemetryError(
                f"photo telemetry needs one file name per row ({len(self.telemetry)}), "
                f"got {len(self.files)}"
            )


def read_exif(path: PathLike, *, utc_offset_s: float = 0.0, ground_alt_m: float = 0.0) -> Telemetry:
    """Telemetry of a folder of JPEGs (or of one JPEG); see :func:`read_photos`."""
    return read_photos(path, utc_offset_s=utc_offset_s, ground_alt_m=ground_alt_m).telemetry


def read_photos(
    path: PathLike, *, utc_offset_s: float = 0.0, ground_alt_m: float = 0.0
) -> PhotoTelemetry:
    """Read the EXIF (and DJI XMP) of a folder of JPEGs, one sample per photo.

    Parameters
    ----------
    path : str or path
        A folder (its ``.jpg``/``.jpeg`` files, not recursing) or one JPEG.
    utc_offset_s : float
        The camera clock's offset from UTC, for photos without ``OffsetTimeOriginal``.
    ground_alt_m : float
        Subtracted from ``GPSAltitude`` for photos without XMP ``RelativeAltitude``.

    Returns
    -------
    PhotoTelemetry
        The telemetry and the file name of each row.

    Examples
    --------
    >>> photos = read_photos("survey/")  # doctest: +SKIP
    >>> photos.files[0], photos.telemetry.lat[0]  # doctest: +SKIP
    """
    check_finite("utc_offset_s", utc_offset_s)
    check_finite("ground_alt_m", ground_alt_m)
    p = Path(path)
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.suffix.lower() in JPEG_SUFFIXES)
        if not files:
            raise TelemetryError(f"{p}: expected a folder of JPEG photos, found none in it")
    elif p.is_file():
        files = [p]
    else:
        raise TelemetryError(f"{p}: expected a JPEG photo or a folder of them, found nothing")

    rows: list[dict[str, float]] = []
    names: list[str] = []
    unusable: list[str] = []
    for f in files:
        row = _read_photo(f, utc_offset_s, ground_alt_m)
        if row is None:
            unusable.append(f.name)
        else:
            rows.append(row)
            names.append(f.name)
    if not rows:
        raise TelemetryError(
            f"{p}: expected photos with an EXIF GPS position and time, "
            f"found none in {len(files)} file{'s' if len(files) != 1 else ''}"
        )

    cols = {k: np.array([r.get(k, _NAN) for r in rows]) for k in dict.fromkeys(_keys(rows))}
    order = np.argsort(cols["t"], kind="stable")
    cols = {k: v[order] for k, v in cols.items()}
    sorted_names = [names[i] for i in order]
    t = cols["t"]
    keep = np.concatenate([[True], np.diff(t) > 0])
    repeated = [n for n, k in zip(sorted_names, keep, strict=True) if not k]
    if unusable or repeated:
        parts = []
        if unusable:
            parts.append(
                f"skipped {len(unusable)} of {len(files)} photos without a readable EXIF GPS "
                f"position and time ({list_items(unusable)})"
            )
        if repeated:
            parts.append(
                f"skipped {len(repeated)} photos taken at the same second as an earlier one "
                f"({list_items(repeated)})"
            )
        warn(f"{p}: " + "; ".join(parts))
    cols = {k: v[keep] for k, v in cols.items()}
    sorted_names = [n for n, k in zip(sorted_names, keep, strict=True) if k]

    yaw = cols.get("flight_yaw_deg", np.full(len(cols["t"]), np.nan))
    for fallback in ("gps_img_direction_deg", "gps_track_deg"):
        if fallback in cols:
            yaw = np.where(np.isfinite(yaw), yaw, cols[fallback])
    if "gimbal_yaw_deg" in cols:
        cols["gimbal_yaw_deg"] = wrap_deg(cols["gimbal_yaw_deg"])
    extra = {k: cols[k] for k in _EXTRA_ORDER if k in cols and bool(np.any(np.isfinite(cols[k])))}
    tel = Telemetry(
        t=cols["t"],
        lon=cols["lon"],
        lat=cols["lat"],
        alt_m=cols["alt_m"],
        yaw_deg=wrap_deg(yaw),
        extra=extra,
        source=str(p),
    )
    return PhotoTelemetry(telemetry=tel, files=tuple(sorted_names))


def _keys(rows: list[dict[str, float]]) -> list[str]:
    return [k for r in rows for k in r]


def _read_photo(f: Path, utc_offset_s: float, ground_alt_m: float) -> dict[str, float] | None:
    try:
        with Image.open(f) as im:
            exif = im.getexif()
            xmp_raw = im.info.get("xmp")
            sub = exif.get_ifd(ExifTags.IFD.Exif)
            gps = exif.get_ifd(ExifTags.IFD.GPSInfo)
    except (UnidentifiedImageError, OSError):
        return None

    t = _exif_time(sub, exif, utc_offset_s)
    lat = _dms(gps.get(_GPS_LAT), gps.get(_GPS_LAT_REF), "S")
    lon = _dms(gps.get(_GPS_LON), gps.get(_GPS_LON_REF), "W")
    if not (math.isfinite(t) and math.isfinite(lat) and math.isfinite(lon)):
        return None
    row: dict[str, float] = {"t": t, "lon": lon, "lat": lat}

    gps_alt = _float(gps.get(_GPS_ALT))
    if _text(gps.get(_GPS_ALT_REF)) in ("\x01", "1"):
        gps_alt = -gps_alt
    row["gps_alt_m"] = gps_alt
    row["gps_track_deg"] = _float(gps.get(_GPS_TRACK))
    row["gps_img_direction_deg"] = _float(gps.get(_GPS_IMG_DIRECTION))
    row["iso"] = _float(sub.get(_ISO))
    row["shutter_s"] = _float(sub.get(_EXPOSURE_TIME))
    row["fnum"] = _float(sub.get(_FNUMBER))
    row.update(_dji_xmp(xmp_raw))
    rel = row.pop("rel_alt_m", _NAN)
    row["alt_m"] = rel if math.isfinite(rel) else gps_alt - ground_alt_m
    return row


def _exif_time(sub: Mapping[int, Any], ifd0: Mapping[int, Any], utc_offset_s: float) -> float:
    raw = _text(sub.get(_DATETIME_ORIGINAL)) or _text(ifd0.get(_DATETIME))
    m = _EXIF_DATE.search(raw)
    if not m:
        return _NAN
    y, mo, d, h, mi, s = (int(g) for g in m.groups())
    if not (1 <= mo <= 12 and 1 <= d <= 31 and h < 24 and mi < 60 and s < 61):
        return _NAN
    t = float(calendar.timegm((y, mo, d, h, mi, s, 0, 0, 0)))
    subsec = _text(sub.get(_SUBSEC_TIME_ORIGINAL)).strip()
    if subsec.isdigit():
        t += float("0." + subsec)
    om = _OFFSET.fullmatch(_text(sub.get(_OFFSET_TIME_ORIGINAL)).strip())
    if om:
        sign = -1.0 if om.group(1) == "-" else 1.0
        return t - sign * (int(om.group(2)) * 3600 + int(om.group(3)) * 60)
    return t - utc_offset_s


def _dms(value: Any, ref: Any, negative_ref: str) -> float:
    if not isinstance(value, tuple) or len(value) != 3:
        return _NAN
    deg = _float(value[0]) + _float(value[1]) / 60.0 + _float(value[2]) / 3600.0
    return -deg if _text(ref).strip().upper() == negative_ref else deg


def _dji_xmp(raw: Any) -> dict[str, float]:
    if not raw:
        return {}
    text = raw.decode("utf-8", errors="replace") if isinstance(raw, bytes) else str(raw)
    out: dict[str, float] = {}
    for m in [*_XMP_ATTR.finditer(text), *_XMP_ELEM.finditer(text)]:
        col = _XMP_COLUMNS.get(m.group(1))
        if col is not None:
            out[col] = _float(m.group(2).strip())
    return out


def _float(x: Any) -> float:
    if x is None:
        return _NAN
    try:
        return float(x)
    except (TypeError, ValueError, ZeroDivisionError):
        return _NAN


def _text(x: Any) -> str:
    if x is None:
        return ""
    if isinstance(x, bytes):
        return x.decode("latin-1").rstrip("\x00")
    return str(x).rstrip("\x00")
