"""DJI subtitle (``.SRT``) telemetry: every layout family DJI has written.

A DJI SRT file is a list of subtitle blocks, one per video frame or per
second. Each block may hold a cue line (``00:00:01,000 --> 00:00:02,000``), a
date-time line and one or more lines of fields. The layout families this
reader knows (``SrtTelemetry.layouts`` names them):

``gps_barometer``
    Mavic Pro / Phantom 3 era: ``HOME(lon,lat) 2017.08.05 14:11:51`` then
    ``GPS(lon,lat,n) BAROMETER:1.9`` (``Hb:``/``Hs:`` in the oldest files).
    The third GPS number is the satellite count, not an altitude.
``gps_dh``
    ``F/2.8, SS 30.15, ISO 260, EV -1.7, GPS (lon, lat, n), D 221.21m,
    H 200.70m, H.S 0.00m/s, V.S 0.00m/s`` (Phantom 4 Pro, Mavic Mini).
``gps_pry``
    The same plus ``HOME (lon, lat, alt)`` and attitude: ``F.PRY (pitch°,
    roll°, yaw°)`` of the aircraft and ``G.PRY (...)`` of the gimbal (P4 RTK).
``bracketed``
    Mavic 2 / Air 2: ``<font>FrameCnt ...`` then ``2019-09-27 10:28:08,438,904``
    then ``[latitude : ..] [longtitude : ..] [altitude: ..]`` (DJI's spelling
    ``longtitude`` and the correct ``longitude`` both occur).
``bracketed_rel_abs``
    Mavic 3 at up to 50 Hz: ``[latitude: ..] [longitude: ..] [rel_alt: ..
    abs_alt: ..]``.
``matrice300``
    ``2022.06.21 16:06:17`` then ``GPS(lat,lon,0.0M) BAROMETER:0.3M``. This
    layout is the one that puts latitude first and marks the third number
    (an altitude) with ``M``; read as lon/lat the sample file would lie in
    rural Tanzania, read as lat/lon it lies by Cádiz.

Time
    ``t`` is Unix seconds. A block's date-time line is the camera's local
    clock; the time zone is not recorded, so it is read as UTC unless
    ``utc_offset_s`` (local minus UTC) says otherwise. Per block:

    1. a date-time with sub-second digits gives ``t`` directly;
    2. otherwise, with a cue line, ``t = cue_start + anchor``, where
       ``anchor`` is date-time minus cue start of the first usable block that
       has both (0 when no block has a date-time). Whole-second clocks thus
       get the cue's finer, never-repeating steps, and blocks without a
       date-time in a file that has some stay on the same clock;
    3. otherwise (no cue, e.g. ``mavic_2_style``) the whole-second date-time.

    When no block has a date-time, ``t`` is seconds since the start of the
    video, ``Telemetry.clock`` is ``"relative"`` and
    :attr:`SrtTelemetry.time_absolute` is False;
    :func:`skyquery.flight.telemetry.clock.resolve_clock` finds the start
    elsewhere (the video's creation time, a date in the file name,
    ``--start``). The cue start of every block is kept as the extra column
    ``video_t_s``.

Altitude
    ``alt_m`` is height above take-off: ``rel_alt``, ``H`` or the barometer
    (``BAROMETER``, ``Hb``) where the block has one. The bracketed
    ``altitude`` and ``abs_alt`` are absolute (kept as ``abs_alt_m``); where a
    block has only those, ``alt_m = abs_alt_m - ground_alt_m``, with
    ``ground_alt_m`` defaulting to the first absolute sample (exact when the
    recording starts on the ground). Blocks with no altitude at all (Mavic 2
    Pro without ``altitude``) get NaN.

Yaw
    ``yaw_deg`` is the aircraft's yaw from ``F.PRY``, wrapped to ``[0, 360)``
    clockwise from north (DJI writes -180..180). Other layouts carry no
    heading, so ``yaw_deg`` is NaN there; the gimbal's yaw is the extra column
    ``gimbal_yaw_deg``.

Broken files (policy)
    A block is usable when it has a GPS fix (two numbers, not ``N/A``, not
    0,0) and a time. Unusable blocks, truncated last blocks included, are
    skipped, and so are blocks whose time does not advance past an earlier
    block; the reader then emits one :class:`~skyquery.errors.TelemetryWarning`
    naming the file and the block numbers it skipped. A file with no usable
    block (empty, only an index, or no GPS at all as in the Mavic Air) raises
    :class:`~skyquery.errors.TelemetryError` naming the file.

Robust to a UTF-8 BOM, CRLF line ends, ``<font>`` tags and extra blank lines.
"""

from __future__ import annotations

import calendar
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from skyquery.errors import TelemetryError
from skyquery.flight.model import Telemetry
from skyquery.flight.telemetry._common import (
    FloatArray,
    PathLike,
    check_finite,
    list_items,
    read_text,
    relative_altitude,
    warn,
    wrap_deg,
)

__all__ = ["SrtTelemetry", "looks_like_srt", "parse_srt", "read_srt"]

_NAN = float("nan")

#: How an SRT starts: a cue number, then a cue time (``00:00:00,000 -->``) or a DJI date.
_SRT_HEAD = re.compile(
    r"^\s*\d+\s*\n\s*(\d+:\d{2}:\d{2}[,.]\d+\s*-->|\d{4}[-.]\d{1,2}[-.]\d{1,2} )"
)
_BLOCK_SEP = re.compile(r"\n[ \t]*\n")
_TAG = re.compile(r"<[^>]*>")
_CUE = re.compile(r"(\d+):(\d{2}):(\d{2})[,.](\d{1,3})\s*-->[^\n]*")
_DATE = re.compile(
    r"(\d{4})[-./](\d{1,2})[-./](\d{1,2})[ T]+(\d{1,2}):(\d{2}):(\d{2})"
    r"(?:[,.](\d{1,6}))?(?:,(\d{3}))?[\d,]*"
)
_PAREN = re.compile(r"([A-Za-z][A-Za-z.]*)\s*\(([^)]*)\)")
_KV = re.compile(r"([A-Za-z_]+)\s*:\s*F?([-+]?\d[\d.]*(?:/[\d.]+)?)")
_LIST_ITEM = re.compile(r"^\s*([A-Za-z][A-Za-z.]*)\s+([-+]?\d[\d.]*|n/a)\s*(?:m/s|m)?\s*$", re.I)
_FNUM_ITEM = re.compile(r"^\s*F/([\d.]+)\s*$")
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:/(?:\d+\.?\d*|\.\d+))?")

#: ``[key : value]`` and ``KEY:value`` names -> column names.
_KV_COLUMNS: Mapping[str, str] = {
    "latitude": "lat",
    "longitude": "lon",
    "longtitude": "lon",
    "rel_alt": "rel_alt_m",
    "abs_alt": "abs_alt_m",
    "altitude": "abs_alt_m",
    "barometer": "baro_alt_m",
    "hb": "baro_alt_m",
    "hs": "hs_m",
    "iso": "iso",
    "shutter": "shutter_s",
    "tv": "shutter_s",
    "fnum": "fnum",
    "ir": "fnum",
    "ev": "ev",
    "ct": "ct_k",
    "focal_len": "focal_len",
    "framecnt": "frame_cnt",
    "srtcnt": "frame_cnt",
    "difftime": "diff_time_ms",
}

#: ``KEY value`` items of the comma-separated layouts -> column names.
_LIST_COLUMNS: Mapping[str, str] = {
    "ss": "shutter_s",
    "iso": "iso",
    "ev": "ev",
    "d": "dist_home_m",
    "h": "rel_alt_m",
    "h.s": "speed_mps",
    "v.s": "vspeed_mps",
}

#: Columns used to build the core columns, never emitted as extras themselves.
_INTERNAL = frozenset({"lat", "lon", "rel_alt_m", "baro_alt_m", "f_yaw_deg"})


@dataclass(frozen=True)
class SrtTelemetry:
    """What :func:`parse_srt` found in one SRT file.

    Parameters
    ----------
    telemetry : Telemetry
        The usable samples, normalised (see the module docstring).
    time_absolute : bool
        True when the file has date-times, so ``telemetry.t`` is Unix time;
        False when ``t`` is seconds since the video start.
    layouts : tuple of str
        The layout families of the usable blocks, in order of first appearance.
    skipped_blocks : tuple of int
        Block numbers skipped for lack of a GPS fix or a time.
    repeated_time_blocks : tuple of int
        Block numbers skipped because their time did not advance.
    """

    telemetry: Telemetry
    time_absolute: bool
    layouts: tuple[str, ...]
    skipped_blocks: tuple[int, ...] = field(default=())
    repeated_time_blocks: tuple[int, ...] = field(default=())


def looks_like_srt(head: str) -> bool:
    """True when a file's first characters are an SRT: a cue number, then a cue time or a date."""
    return _SRT_HEAD.match(head) is not None


def read_srt(
    path: PathLike, *, utc_offset_s: float = 0.0, ground_alt_m: float | None = None
) -> Telemetry:
    """Read a DJI SRT file into normalised telemetry.

    Parameters
    ----------
    path : str or path
        The ``.SRT`` file.
    utc_offset_s : float
        The camera clock's offset from UTC (local minus UTC), in seconds.
    ground_alt_m : float, optional
        Absolute altitude of the take-off point, for blocks that only carry an
        absolute altitude; default: the first absolute sample.

    Returns
    -------
    Telemetry
        See the module docstring for time, altitude and yaw rules.

    Examples
    --------
    >>> tel = read_srt("DJI_0001.SRT")  # doctest: +SKIP
    >>> tel.t[0], tel.lat[0], tel.lon[0]  # doctest: +SKIP
    """
    return parse_srt(path, utc_offset_s=utc_offset_s, ground_alt_m=ground_alt_m).telemetry


def parse_srt(
    path: PathLike, *, utc_offset_s: float = 0.0, ground_alt_m: float | None = None
) -> SrtTelemetry:
    """Read a DJI SRT file and report how its time was anchored and what was skipped.

    Same parameters as :func:`read_srt`; returns an :class:`SrtTelemetry`.
    Warns with :class:`~skyquery.errors.TelemetryWarning` when blocks were
    skipped and raises :class:`~skyquery.errors.TelemetryError` when none is usable.
    """
    check_finite("utc_offset_s", utc_offset_s)
    check_finite("ground_alt_m", ground_alt_m, allow_none=True)
    source = str(path)
    text = read_text(path)
    chunks = [c for c in _BLOCK_SEP.split(text.strip()) if c.strip()]
    if not chunks:
        raise TelemetryError(f"{source}: expected DJI SRT subtitle blocks, found an empty file")

    blocks = [_parse_block(c, i + 1) for i, c in enumerate(chunks)]
    good = [b for b in blocks if b.usable]
    skipped = tuple(b.number for b in blocks if not b.usable)
    if not good:
        noun = "block" if len(blocks) == 1 else "blocks"
        raise TelemetryError(
            f"{source}: expected at least one SRT block with a GPS position and a time, "
            f"found none in {len(blocks)} {noun}"
        )

    cue = np.array([b.cue_s for b in good])
    date = np.array([b.date_s for b in good]) - float(utc_offset_s)
    subsec = np.array([b.date_subsec for b in good])
    has_cue = np.isfinite(cue)
    has_date = np.isfinite(date)
    both = np.flatnonzero(has_cue & has_date)
    anchor = float(date[both[0]] - cue[both[0]]) if len(both) else 0.0
    t = np.where(has_date & subsec, date, np.where(has_cue, cue + anchor, date))

    # Keep a block only when its time passes every earlier block's time.
    prev_max = np.concatenate([[-np.inf], np.maximum.accumulate(t)[:-1]])
    keep = t > prev_max
    numbers = np.array([b.number for b in good])
    repeated = tuple(int(n) for n in numbers[~keep])
    if skipped or repeated:
        parts = []
        if skipped:
            parts.append(
                f"skipped {len(skipped)} of {len(blocks)} SRT blocks without a usable GPS "
                f"position or time (blocks {list_items(skipped)})"
            )
        if repeated:
            parts.append(
                f"skipped {len(repeated)} blocks whose time does not advance "
                f"(blocks {list_items(repeated)})"
            )
        warn(f"{source}: " + "; ".join(parts))

    good = [b for b, k in zip(good, keep, strict=True) if k]
    t = t[keep]
    cols = _columns(good)
    abs_alt = cols.get("abs_alt_m", np.full(len(good), np.nan))
    rel = cols.get("rel_alt_m", np.full(len(good), np.nan))
    baro = cols.get("baro_alt_m", np.full(len(good), np.nan))
    alt = np.where(np.isfinite(rel), rel, baro)
    alt = np.where(np.isfinite(alt), alt, relative_altitude(abs_alt, ground_alt_m))
    yaw = cols.get("f_yaw_deg", np.full(len(good), np.nan))
    extra = {k: v for k, v in cols.items() if k not in _INTERNAL}
    extra["video_t_s"] = cue[keep]
    tel = Telemetry.from_columns(
        t=t,
        lon=cols["lon"],
        lat=cols["lat"],
        alt_m=alt,
        yaw_deg=wrap_deg(yaw),
        extra=extra,
        source=source,
        clock="absolute" if bool(np.any(has_date)) else "relative",
    )
    layouts = tuple(dict.fromkeys(b.layout for b in good))
    return SrtTelemetry(
        telemetry=tel,
        time_absolute=bool(np.any(has_date)),
        layouts=layouts,
        skipped_blocks=skipped,
        repeated_time_blocks=repeated,
    )


@dataclass
class _Block:
    number: int
    cue_s: float = _NAN
    date_s: float = _NAN
    date_subsec: bool = False
    layout: str = "none"
    values: dict[str, float] = field(default_factory=dict)

    @property
    def usable(self) -> bool:
        lat = self.values.get("lat", _NAN)
        lon = self.values.get("lon", _NAN)
        if not (math.isfinite(lat) and math.isfinite(lon)):
            return False
        if lat == 0.0 and lon == 0.0:  # DJI's "no fix"
            return False
        if abs(lat) > 90.0 or abs(lon) > 180.0:
            return False
        return math.isfinite(self.cue_s) or math.isfinite(self.date_s)


def _parse_block(chunk: str, ordinal: int) -> _Block:
    lines = chunk.strip().split("\n")
    first = lines[0].strip()
    number = int(first) if first.isdigit() else ordinal
    body = _TAG.sub(" ", "\n".join(lines[1:] if first.isdigit() else lines))
    block = _Block(number=number)

    m = _CUE.search(body)
    if m:
        h, mi, s, ms = m.groups()
        block.cue_s = int(h) * 3600 + int(mi) * 60 + int(s) + int(ms.ljust(3, "0")) / 1000.0
        body = body[: m.start()] + body[m.end() :]
    m = _DATE.search(body)
    if m:
        block.date_s, block.date_subsec = _date_seconds(m)
        body = body[: m.start()] + body[m.end() :]

    v = block.values
    layout_gps = ""
    for m in _PAREN.finditer(body):
        key = m.group(1).lower()
        parts = [p.strip() for p in m.group(2).split(",")]
        nums = [_number(p) for p in parts]
        if key == "gps" and len(nums) >= 2:
            if len(parts) >= 3 and parts[2].lower().endswith("m"):
                v["lat"], v["lon"], v["gps_alt_m"] = nums[0], nums[1], nums[2]
                layout_gps = "matrice300"
            else:
                v["lon"], v["lat"] = nums[0], nums[1]
                if len(nums) >= 3:
                    v["satellites"] = nums[2]
                layout_gps = "gps"
        elif key == "home" and len(nums) >= 2:
            v["home_lon"], v["home_lat"] = nums[0], nums[1]
            if len(nums) >= 3:
                v["home_alt_m"] = nums[2]
        elif key in ("f.pry", "g.pry") and len(nums) == 3:
            prefix = "" if key == "f.pry" else "gimbal_"
            v[f"{prefix}pitch_deg"], v[f"{prefix}roll_deg"] = nums[0], nums[1]
            if key == "f.pry":
                v["f_yaw_deg"] = nums[2]
            else:
                v["gimbal_yaw_deg"] = float(wrap_deg(nums[2]))
    body = _PAREN.sub(" ", body)

    for m in _KV.finditer(body):
        col = _KV_COLUMNS.get(m.group(1).lower())
        if col is not None:
            v[col] = _value(col, m.group(2))
    for line in body.split("\n"):
        if ":" in line:
            continue
        for item in line.split(","):
            fm = _FNUM_ITEM.match(item)
            if fm:
                v["fnum"] = _number(fm.group(1))
                continue
            lm = _LIST_ITEM.match(item)
            if lm:
                col = _LIST_COLUMNS.get(lm.group(1).lower())
                if col is not None:
                    v[col] = _value(col, lm.group(2))

    if layout_gps == "matrice300":
        block.layout = "matrice300"
    elif layout_gps == "gps":
        if "f_yaw_deg" in v:
            block.layout = "gps_pry"
        elif "dist_home_m" in v or "rel_alt_m" in v:
            block.layout = "gps_dh"
        else:
            block.layout = "gps_barometer"
    elif "lat" in v or "lon" in v:
        block.layout = "bracketed_rel_abs" if "rel_alt_m" in v else "bracketed"
    return block


def _date_seconds(m: re.Match[str]) -> tuple[float, bool]:
    y, mo, d, h, mi, s, frac1, frac2 = m.groups()
    try:
        whole = calendar.timegm((int(y), int(mo), int(d), int(h), int(mi), int(s), 0, 0, 0))
    except (ValueError, OverflowError):
        return _NAN, False
    if not (1 <= int(mo) <= 12 and 1 <= int(d) <= 31 and int(h) < 24 and int(mi) < 60):
        return _NAN, False
    if frac1 is None:
        return float(whole), False
    if frac2 is not None:  # "21,745,078": milliseconds, then microseconds
        return whole + int(frac1) / 1e3 + int(frac2) / 1e6, True
    return whole + float("0." + frac1), True


def _number(s: str) -> float:
    m = _NUMBER.match(s.strip())
    if not m:
        return _NAN
    txt = m.group(0)
    if "/" in txt:
        num, den = txt.split("/")
        return float(num) / float(den) if float(den) != 0 else _NAN
    return float(txt)


def _value(col: str, raw: str) -> float:
    x = _number(raw)
    if col == "shutter_s":
        # "1/4000.0" is already an exposure time; a bare "400" means 1/400 s.
        return x if "/" in raw else (1.0 / x if x else _NAN)
    if col == "fnum" and x > 50:  # "fnum : 280" is f/2.8
        return x / 100.0
    return x


def _columns(blocks: list[_Block]) -> dict[str, FloatArray]:
    keys = dict.fromkeys(k for b in blocks for k in b.values)
    return {k: np.array([b.values.get(k, _NAN) for b in blocks], dtype=np.float64) for k in keys}
