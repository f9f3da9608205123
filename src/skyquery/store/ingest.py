"""Ingest: put a flight (its record, telemetry and video metadata) into the catalog.

Ingest is idempotent by flight id. The same content a second time is reported
as ``"already stored"`` and writes nothing; other content under a stored id is a
:class:`~skyquery.errors.FlightConflictError`. Every check that can fail on bad
input (flight directory layout, the video, telemetry coverage, conflicts) runs
before the first write, and all writes for a flight happen in one DuckDB
transaction, so a failed or killed ingest leaves the store as it was. The
flight row, which makes a flight visible, is written last, with status
``'complete'``; a row left in another status (by an older or interrupted writer)
is cleaned up and redone by the next ingest.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import duckdb
import numpy as np
import pyarrow as pa

from skyquery.errors import (
    FlightConflictError,
    ParamError,
    StoreError,
    TelemetryCoverageError,
    TelemetryWarning,
)
from skyquery.flight.io import FLIGHT_JSON, LAYERS_DIR, read_flight_dir
from skyquery.flight.model import Flight, Telemetry
from skyquery.geo.camera import DEFAULT_FOV_X_DEG, Intrinsics
from skyquery.geo.crs import Region
from skyquery.store.catalog import (
    ROW_TABLES,
    Catalog,
    MediaInfo,
    first_row,
    media_info_from,
    now_t,
)
from skyquery.store.layers import RegionLayer, put_region_layers, read_layers_dir

Progress = Callable[[str], None]


@dataclass(frozen=True)
class IngestParams:
    """How strict ingest is.

    Parameters
    ----------
    coverage_tolerance_s : float
        How far (seconds) the video may run past either end of the telemetry.
        DJI SRT blocks and flight logs stamp the start of each interval, so the
        last sample sits up to one interval before the video's end.
    """

    coverage_tolerance_s: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.coverage_tolerance_s) and self.coverage_tolerance_s >= 0):
            raise ParamError(
                f"coverage_tolerance_s must be a finite number >= 0, "
                f"got {self.coverage_tolerance_s!r}"
            )


@dataclass(frozen=True)
class IngestResult:
    """What one ingest did: ``status`` is ``"stored"`` or ``"already stored"``."""

    flight_id: str
    status: str
    telemetry_rows: int
    media: MediaInfo
    content_hash: str


@dataclass(frozen=True)
class PreparedIngest:
    """A flight that passed every input check, ready for :func:`commit_ingest`.

    Built by :func:`prepare_flight_dir` or :func:`prepare_flight`, which read
    and check everything without touching a store.
    """

    flight: Flight
    telemetry: Telemetry
    telemetry_rows: pa.Table
    media: MediaInfo
    content_hash: str
    origin: str
    telemetry_path: str | None
    layers: tuple[RegionLayer, ...] = ()


def ingest_flight_dir(
    cat: Catalog,
    path: str | Path,
    params: IngestParams | None = None,
    progress: Progress | None = None,
) -> IngestResult:
    """Ingest a flight directory (see :mod:`skyquery.flight.io`).

    Examples
    --------
    >>> with Catalog.open("skyquery.duckdb") as cat:          # doctest: +SKIP
    ...     ingest_flight_dir(cat, "flights/f001").status
    'stored'
    """
    return commit_ingest(cat, prepare_flight_dir(path, params, progress), progress)


def ingest_flight(
    cat: Catalog,
    flight: Flight,
    telemetry: Telemetry,
    media_path: str | Path,
    *,
    telemetry_path: str | Path | None = None,
    params: IngestParams | None = None,
    progress: Progress | None = None,
) -> IngestResult:
    """Ingest a flight given as its parts: record, telemetry and a video or frames folder.

    Raises
    ------
    VideoError
        The video is missing, unreadable or corrupt.
    TelemetryCoverageError
        The telemetry does not cover the video's time span.
    FlightConflictError
        The flight id is stored with different content.
    StoreError
        The flight's region is stored with another anchor.
    """
    prepared = prepare_flight(
        flight,
        telemetry,
        media_path,
        telemetry_path=telemetry_path,
        params=params,
        progress=progress,
    )
    return commit_ingest(cat, prepared, progress)


def prepare_flight_dir(
    path: str | Path, params: IngestParams | None = None, progress: Progress | None = None
) -> PreparedIngest:
    """Read and check a flight directory for ingest (no store is touched).

    Telemetry without dates (a relative clock) is put on flight.json's
    ``start_t``: its ``t = 0`` is frame 0. When the telemetry is the video's own
    record (an SRT) or the flight is simulated, the video must also run as long
    as the telemetry: a video cut short by an interrupted recording or
    simulation is refused rather than stored as a complete flight. The
    directory's ``layers/`` are read and checked here and stored by
    :func:`commit_ingest`.
    """
    step = progress or _no_progress
    step("reading flight directory")
    fd = read_flight_dir(path)
    telemetry = fd.telemetry
    if telemetry.clock == "relative":
        telemetry = telemetry.anchored(fd.flight.start_t)
    layers_dir = fd.root / LAYERS_DIR
    layers = tuple(read_layers_dir(layers_dir)) if layers_dir.is_dir() else ()
    whole_video = fd.telemetry_path.suffix.lower() == ".srt" or "simulator" in fd.flight.extra
    prepared = prepare_flight(
        fd.flight,
        telemetry,
        fd.media_path,
        telemetry_path=fd.telemetry_path,
        params=params,
        progress=progress,
        origin=str(fd.root / FLIGHT_JSON),
        video_spans_telemetry=whole_video,
    )
    return dataclasses.replace(prepared, layers=layers)


def prepare_video(
    video: str | Path,
    telemetry_path: str | Path,
    *,
    flight_id: str | None = None,
    drone: str = "",
    fov_x_deg: float = DEFAULT_FOV_X_DEG,
    region_name: str | None = None,
    anchor_lonlat: tuple[float, float] | None = None,
    start: str | float | None = None,
    telemetry_offset_s: float = 0.0,
    fps: float | None = None,
    params: IngestParams | None = None,
    progress: Progress | None = None,
) -> PreparedIngest:
    """Read and check a bare video (or frames folder) and its telemetry file for ingest.

    ``start`` (ISO 8601 or Unix seconds) is the Unix time of frame 0. For
    telemetry without dates it also anchors the telemetry's clock; without
    it the clock comes from the video's creation time or a date in the file
    names (:func:`skyquery.flight.telemetry.clock.resolve_clock`). When no
    source has a date, the flight is stored on the relative clock and a
    :class:`~skyquery.errors.TelemetryWarning` says so. Other parameters as
    in :func:`flight_from_video`. No store is touched.
    """
    from skyquery.flight.telemetry import parse_start, read_telemetry, resolve_clock
    from skyquery.flight.telemetry.clock import relative_clock_message

    step = progress or _no_progress
    start_t = None if start is None else parse_start(start)
    step("reading telemetry")
    telemetry = read_telemetry(telemetry_path)
    if telemetry.clock == "relative":
        media = Path(video)
        telemetry = resolve_clock(
            telemetry, telemetry_path, start_t=start_t, video=media if media.is_file() else None
        )
        if telemetry.clock == "relative":
            warnings.warn(relative_clock_message(telemetry), TelemetryWarning, stacklevel=2)
    flight = flight_from_video(
        video,
        telemetry,
        flight_id=flight_id,
        drone=drone,
        fov_x_deg=fov_x_deg,
        region_name=region_name,
        anchor_lonlat=anchor_lonlat,
        start_t=start_t,
        telemetry_offset_s=telemetry_offset_s,
        fps=fps,
    )
    return prepare_flight(
        flight, telemetry, video, telemetry_path=telemetry_path, params=params, progress=progress
    )


def prepare_flight(
    flight: Flight,
    telemetry: Telemetry,
    media_path: str | Path,
    *,
    telemetry_path: str | Path | None = None,
    params: IngestParams | None = None,
    progress: Progress | None = None,
    origin: str | None = None,
    video_spans_telemetry: bool = False,
) -> PreparedIngest:
    """Probe the media, check telemetry coverage and build the rows (no store is touched).

    With ``video_spans_telemetry`` the video must also run until the
    telemetry's last sample (within the tolerance), as it does when the
    telemetry was recorded with the video.
    """
    p = params or IngestParams()
    step = progress or _no_progress
    media = Path(media_path)
    tel_src = str(telemetry_path) if telemetry_path is not None else telemetry.source
    step("probing video")
    info = _probe(media, flight)
    check_coverage(flight, telemetry, info, p.coverage_tolerance_s, tel_src)
    if video_spans_telemetry:
        check_video_length(flight, telemetry, info, p.coverage_tolerance_s, tel_src)
    step("converting telemetry")
    return PreparedIngest(
        flight=flight,
        telemetry=telemetry,
        telemetry_rows=telemetry_table(flight, telemetry),
        media=info,
        content_hash=content_hash(flight, telemetry, info),
        origin=origin or str(media),
        telemetry_path=None if telemetry_path is None else str(Path(telemetry_path).resolve()),
    )


def commit_ingest(
    cat: Catalog, prepared: PreparedIngest, progress: Progress | None = None
) -> IngestResult:
    """Write a prepared flight in one transaction, or report it as already stored.

    Raises
    ------
    FlightConflictError
        The flight id is stored with different content.
    StoreError
        The flight's region is stored with another anchor.
    """
    (progress or _no_progress)("writing store")
    flight, telemetry, info = prepared.flight, prepared.telemetry, prepared.media
    chash = prepared.content_hash
    with cat.transaction() as cur:
        existing = first_row(
            cur, "SELECT content_hash, status FROM flights WHERE id = ?", [flight.id]
        )
        if existing is not None and existing[1] == "complete":
            if existing[0] == chash:
                return IngestResult(flight.id, "already stored", len(telemetry), info, chash)
            raise FlightConflictError(
                f"flight {flight.id!r} from {prepared.origin} is already in store "
                f"{cat.path} with different content (stored hash {existing[0][:12]}, "
                f"new {chash[:12]})"
            )
        if existing is not None:  # a partial flight left by an interrupted writer
            for t in ROW_TABLES:
                cur.execute(f"DELETE FROM {t} WHERE flight_id = ?", [flight.id])
            cur.execute("DELETE FROM flights WHERE id = ?", [flight.id])
        _put_region(cur, flight.region, cat.path)
        if prepared.layers:
            put_region_layers(cur, flight.region.name, list(prepared.layers), flight.id)
        cur.register("_tel_in", prepared.telemetry_rows)
        cur.execute(
            "INSERT INTO telemetry SELECT ?, t, lon, lat, alt_m, yaw_deg, x_m, y_m, yaw_rad "
            "FROM _tel_in",
            [flight.id],
        )
        cur.unregister("_tel_in")
        if telemetry.extra:
            names = sorted(telemetry.extra)
            extra_tbl = pa.table(
                {
                    "name": pa.array(names, pa.string()),
                    "values": pa.array(
                        [np.asarray(telemetry.extra[n], dtype=np.float64) for n in names],
                        pa.list_(pa.float64()),
                    ),
                }
            )
            cur.register("_extra_in", extra_tbl)
            cur.execute(
                'INSERT INTO telemetry_extra SELECT ?, name, "values" FROM _extra_in', [flight.id]
            )
            cur.unregister("_extra_in")
        cur.execute(
            "INSERT INTO flights VALUES (?, ?, ?, ?, ?, ?, 'complete', ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            [
                flight.id,
                flight.drone,
                flight.region.name,
                flight.start_t,
                _canonical_json(flight),
                chash,
                now_t(),
                info.kind,
                info.path,
                info.fps,
                info.frame_count,
                info.duration_s,
                info.width_px,
                info.height_px,
                prepared.telemetry_path,
            ],
        )
    return IngestResult(flight.id, "stored", len(telemetry), info, chash)


def flight_from_video(
    video: str | Path,
    telemetry: Telemetry,
    *,
    flight_id: str | None = None,
    drone: str = "",
    fov_x_deg: float = DEFAULT_FOV_X_DEG,
    region_name: str | None = None,
    anchor_lonlat: tuple[float, float] | None = None,
    start_t: float | None = None,
    telemetry_offset_s: float = 0.0,
    fps: float | None = None,
) -> Flight:
    """Build the flight record for a bare video (or frames folder) and its telemetry.

    Defaults: the id is the video's file stem, the camera an ideal lens with
    ``fov_x_deg`` at the video's size, the region is named after the flight
    (``region_name``) and anchored at the first telemetry fix (``anchor_lonlat``),
    and frame 0 is at the first telemetry sample plus ``telemetry_offset_s``, as
    with a DJI SRT.
    """
    from skyquery.flight.video import probe_video

    path = Path(video)
    info = probe_video(path, fps)
    fid = flight_id or path.stem
    if len(telemetry) == 0:
        raise TelemetryCoverageError(f"telemetry {telemetry.source or '?'} has no samples")
    lon, lat = anchor_lonlat or (float(telemetry.lon[0]), float(telemetry.lat[0]))
    reg = Region(region_name or fid, lon, lat)
    t0 = float(telemetry.t[0]) + telemetry_offset_s if start_t is None else float(start_t)
    return Flight(
        id=fid,
        drone=drone,
        region=reg,
        camera=Intrinsics.from_fov(info.width_px, info.height_px, fov_x_deg),
        start_t=t0,
        fps=float(info.fps),
        telemetry_offset_s=float(telemetry_offset_s),
        # Kept in flight.json's content so the store says that start_t is not Unix time.
        extra={"clock": "relative"} if telemetry.clock == "relative" else {},
    )


def check_coverage(
    flight: Flight, telemetry: Telemetry, info: MediaInfo, tolerance_s: float, source: str
) -> None:
    """Check that the telemetry spans the video (frame 0 to the end) within ``tolerance_s``.

    Raises
    ------
    TelemetryCoverageError
        Naming the telemetry file and both spans, in seconds from frame 0.
    """
    if len(telemetry) == 0:
        raise TelemetryCoverageError(f"telemetry {source} has no samples")
    t0, t1 = telemetry.span_s
    a = t0 + flight.telemetry_offset_s - flight.start_t
    b = t1 + flight.telemetry_offset_s - flight.start_t
    if a > tolerance_s or b < info.duration_s - tolerance_s:
        raise TelemetryCoverageError(
            f"telemetry {source} covers {a:.3f} s to {b:.3f} s from the first frame, "
            f"but the video {info.path} runs 0 s to {info.duration_s:.3f} s "
            f"(tolerance {tolerance_s:g} s)"
        )


def check_video_length(
    flight: Flight, telemetry: Telemetry, info: MediaInfo, tolerance_s: float, source: str
) -> None:
    """Check that the video runs until the telemetry's last sample, within ``tolerance_s``.

    Raises
    ------
    TelemetryCoverageError
        The video is shorter, as an interrupted recording or simulation leaves it.
    """
    _, t1 = telemetry.span_s
    b = t1 + flight.telemetry_offset_s - flight.start_t
    if info.duration_s < b - tolerance_s:
        raise TelemetryCoverageError(
            f"expected the video {info.path} to run as long as telemetry {source} "
            f"({b:.3f} s from the first frame, tolerance {tolerance_s:g} s), got "
            f"{info.duration_s:.3f} s: an interrupted recording or simulation leaves a short video"
        )


def telemetry_table(flight: Flight, telemetry: Telemetry) -> pa.Table:
    """The telemetry as the store keeps it, with ``x_m, y_m`` in the flight's region frame."""
    x_m, y_m = flight.region.to_local(telemetry.lon, telemetry.lat)
    return pa.table(
        {
            "t": telemetry.t,
            "lon": telemetry.lon,
            "lat": telemetry.lat,
            "alt_m": telemetry.alt_m,
            "yaw_deg": telemetry.yaw_deg,
            "x_m": x_m,
            "y_m": y_m,
            "yaw_rad": telemetry.yaw_rad(),
        }
    )


def content_hash(flight: Flight, telemetry: Telemetry, info: MediaInfo) -> str:
    """SHA-256 of what makes a flight the same flight.

    It covers flight.json's content, every telemetry value, and the media's
    kind, frame rate, frame count, size and byte length. The media's path is
    left out (moving a flight directory does not change it), and so are the
    video's bytes, which would cost a full read of the file per ingest.
    """
    h = hashlib.sha256()
    h.update(_canonical_json(flight).encode())
    for name in ("t", "lon", "lat", "alt_m", "yaw_deg"):
        h.update(name.encode())
        h.update(np.ascontiguousarray(getattr(telemetry, name), dtype="<f8").tobytes())
    for name in sorted(telemetry.extra):
        h.update(name.encode())
        h.update(np.ascontiguousarray(telemetry.extra[name], dtype="<f8").tobytes())
    media = [info.kind, info.fps, info.frame_count, info.width_px, info.height_px]
    h.update(json.dumps([*media, _byte_size(Path(info.path))]).encode())
    return h.hexdigest()


# ----- internals ------------------------------------------------------------------------


def _no_progress(_: str) -> None:
    return None


def _probe(media: Path, flight: Flight) -> MediaInfo:
    from skyquery.flight.video import probe_video

    kind = "frames" if media.is_dir() else "video"
    info = probe_video(media, flight.fps if kind == "frames" else None)
    return media_info_from(info, kind)


def _put_region(cur: duckdb.DuckDBPyConnection, region: Region, store: str) -> None:
    row = first_row(cur, "SELECT anchor_lon, anchor_lat FROM regions WHERE name = ?", [region.name])
    if row is None:
        cur.execute(
            "INSERT INTO regions VALUES (?, ?, ?)",
            [region.name, float(region.anchor_lon), float(region.anchor_lat)],
        )
    elif (row[0], row[1]) != (float(region.anchor_lon), float(region.anchor_lat)):
        raise StoreError(
            f"region {region.name!r} is anchored at ({row[0]}, {row[1]}) in store {store}, "
            f"but the flight gives ({region.anchor_lon}, {region.anchor_lat})"
        )


def _canonical_json(flight: Flight) -> str:
    return json.dumps(flight.to_dict(), sort_keys=True, separators=(",", ":"))


def _byte_size(p: Path) -> int:
    if p.is_dir():
        return sum(f.stat().st_size for f in p.iterdir() if f.is_file())
    return p.stat().st_size
