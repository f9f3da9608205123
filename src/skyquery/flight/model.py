"""The flight model: columnar telemetry, per-frame metadata and the flight record.

Telemetry is normalised at the reader boundary: time in seconds since the Unix
epoch (UTC) -- or, when no source gave a date, seconds since the recording
started, marked ``Telemetry.clock == "relative"`` -- WGS84 lon/lat, altitude in
metres above the take-off point, yaw in degrees clockwise from north (NaN when
the source has none). Conversion to the
internal heading (radians counter-clockwise from east) happens once, in
:meth:`Telemetry.yaw_rad`.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from skyquery.arrays import FloatArray
from skyquery.errors import ParamError, TelemetryError
from skyquery.geo.camera import Intrinsics
from skyquery.geo.crs import Region, yaw_deg_cw_north_to_rad_ccw_east

#: The normalised columns every reader fills, in CSV order.
CORE_COLUMNS: tuple[str, ...] = ("t", "lon", "lat", "alt_m", "yaw_deg")

#: What ``Telemetry.t`` counts: Unix seconds (``"absolute"``), or seconds since the
#: recording started, when no source gave a date (``"relative"``).
CLOCKS: tuple[str, ...] = ("absolute", "relative")


class TelemetrySample(NamedTuple):
    """One telemetry row, for the edges of the system (never in hot paths)."""

    t: float
    lon: float
    lat: float
    alt_m: float
    yaw_deg: float


@dataclass(frozen=True)
class Telemetry:
    """Parallel columns of telemetry samples, sorted by time.

    Parameters
    ----------
    t : array of float
        Seconds since the Unix epoch (UTC), strictly increasing.
    lon, lat : array of float
        WGS84 degrees.
    alt_m : array of float
        Metres above the take-off point (the region's ground plane).
    yaw_deg : array of float
        Degrees clockwise from north; NaN where unknown.
    extra : dict of str to array
        Further columns of the same length (``pitch_deg``, ``speed_mps``, ...).
    source : str
        Where the samples came from (a path or a description), for messages.
    clock : {"absolute", "relative"}
        ``"absolute"``: ``t`` is Unix seconds. ``"relative"``: no source gave a
        date, so ``t`` is seconds since the recording started (see
        :meth:`anchored`).

    Examples
    --------
    >>> tel = Telemetry.from_columns(t=[0.0, 1.0], lon=[8.0, 8.0], lat=[50.0, 50.0001],
    ...                              alt_m=[60.0, 60.0], yaw_deg=[0.0, 0.0])
    >>> len(tel)
    2
    """

    t: FloatArray
    lon: FloatArray
    lat: FloatArray
    alt_m: FloatArray
    yaw_deg: FloatArray
    extra: Mapping[str, FloatArray] = field(default_factory=dict)
    source: str = ""
    clock: str = "absolute"

    def __post_init__(self) -> None:
        if self.clock not in CLOCKS:
            raise ParamError(
                f"telemetry clock must be one of {', '.join(CLOCKS)}, got {self.clock!r}"
            )
        n = len(self.t)
        for name in CORE_COLUMNS[1:]:
            col = getattr(self, name)
            if len(col) != n:
                raise TelemetryError(
                    f"telemetry column {name!r} must have {n} rows like 't', got {len(col)}"
                )
        for name, col in self.extra.items():
            if len(col) != n:
                raise TelemetryError(
                    f"telemetry column {name!r} must have {n} rows like 't', got {len(col)}"
                )
        if n > 1 and not bool(np.all(np.diff(self.t) > 0)):
            raise TelemetryError(
                f"telemetry times must be strictly increasing{self._where()}, "
                "got repeated or decreasing times"
            )

    def _where(self) -> str:
        return f" in {self.source}" if self.source else ""

    @classmethod
    def from_columns(
        cls,
        *,
        t: npt.ArrayLike,
        lon: npt.ArrayLike,
        lat: npt.ArrayLike,
        alt_m: npt.ArrayLike,
        yaw_deg: npt.ArrayLike | None = None,
        extra: Mapping[str, npt.ArrayLike] | None = None,
        source: str = "",
        sort: bool = True,
        clock: str = "absolute",
    ) -> Telemetry:
        """Build from array-likes; sorts by time and drops exact duplicate times."""
        t_a = np.asarray(t, dtype=np.float64)
        cols = {
            "lon": np.asarray(lon, dtype=np.float64),
            "lat": np.asarray(lat, dtype=np.float64),
            "alt_m": np.asarray(alt_m, dtype=np.float64),
            "yaw_deg": (
                np.full(t_a.shape, np.nan)
                if yaw_deg is None
                else np.asarray(yaw_deg, dtype=np.float64)
            ),
        }
        ex = {k: np.asarray(v, dtype=np.float64) for k, v in (extra or {}).items()}
        for name, col in [*cols.items(), *ex.items()]:
            if col.shape != t_a.shape:
                raise TelemetryError(
                    f"telemetry column {name!r} must have {t_a.shape[0]} rows like 't', "
                    f"got {col.shape[0] if col.ndim else 0}" + (f" in {source}" if source else "")
                )
        if sort and len(t_a) > 1:
            order = np.argsort(t_a, kind="stable")
            t_sorted = t_a[order]
            keep = np.concatenate([[True], np.diff(t_sorted) > 0])
            idx = order[keep]
            t_a = t_a[idx]
            cols = {k: v[idx] for k, v in cols.items()}
            ex = {k: v[idx] for k, v in ex.items()}
        return cls(t=t_a, extra=ex, source=source, clock=clock, **cols)

    @classmethod
    def empty(cls, source: str = "") -> Telemetry:
        """A telemetry table with no rows."""
        z = np.zeros(0, dtype=np.float64)
        return cls(t=z, lon=z, lat=z, alt_m=z, yaw_deg=z, source=source)

    def __len__(self) -> int:
        return len(self.t)

    def __getitem__(self, sel: npt.ArrayLike | slice) -> Telemetry:
        """Row selection by boolean mask, index array or slice."""
        idx: Any = sel if isinstance(sel, slice) else np.asarray(sel)
        return Telemetry(
            t=self.t[idx],
            lon=self.lon[idx],
            lat=self.lat[idx],
            alt_m=self.alt_m[idx],
            yaw_deg=self.yaw_deg[idx],
            extra={k: v[idx] for k, v in self.extra.items()},
            source=self.source,
            clock=self.clock,
        )

    def rows(self) -> Iterator[TelemetrySample]:
        """Iterate samples as named tuples (for printing and tests)."""
        for i in range(len(self)):
            yield TelemetrySample(
                float(self.t[i]),
                float(self.lon[i]),
                float(self.lat[i]),
                float(self.alt_m[i]),
                float(self.yaw_deg[i]),
            )

    @property
    def has_yaw(self) -> bool:
        """True when at least one sample carries a heading."""
        return bool(np.any(np.isfinite(self.yaw_deg)))

    @property
    def span_s(self) -> tuple[float, float]:
        """(first, last) sample time; raises on empty telemetry."""
        if len(self) == 0:
            raise TelemetryError(f"telemetry{self._where()} has no samples")
        return float(self.t[0]), float(self.t[-1])

    def yaw_rad(self) -> FloatArray:
        """Heading in radians counter-clockwise from east (the paper's alpha)."""
        return yaw_deg_cw_north_to_rad_ccw_east(self.yaw_deg)

    def shifted(self, dt_s: float, *, clock: str | None = None) -> Telemetry:
        """The same samples with every time moved by ``dt_s`` seconds.

        ``clock`` sets the result's :attr:`clock` (default: unchanged).
        """
        return Telemetry(
            t=self.t + float(dt_s),
            lon=self.lon,
            lat=self.lat,
            alt_m=self.alt_m,
            yaw_deg=self.yaw_deg,
            extra=dict(self.extra),
            source=self.source,
            clock=self.clock if clock is None else clock,
        )

    def anchored(self, start_t: float) -> Telemetry:
        """A relative clock put on Unix time: ``t`` becomes ``start_t + t``.

        Parameters
        ----------
        start_t : float
            Unix time (UTC seconds) of the recording's ``t = 0``.

        Raises
        ------
        ParamError
            The clock is already absolute (anchoring it again would move every
            sample by decades), or ``start_t`` is not finite.

        Examples
        --------
        >>> rel = Telemetry.from_columns(t=[0.0, 1.0], lon=[8.0, 8.0], lat=[50.0, 50.0],
        ...                              alt_m=[60.0, 60.0], clock="relative")
        >>> rel.anchored(1700000000.0).t.tolist(), rel.anchored(1700000000.0).clock
        ([1700000000.0, 1700000001.0], 'absolute')
        """
        if self.clock != "relative":
            raise ParamError(
                f"expected telemetry with a relative clock to anchor{self._where()}, "
                "got one that is already in Unix seconds"
            )
        if not np.isfinite(start_t):
            raise ParamError(f"expected a finite start time, got {start_t!r}")
        return self.shifted(float(start_t), clock="absolute")


@dataclass(frozen=True)
class FrameMeta:
    """Where and when one video frame was taken, before alignment."""

    flight_id: str
    frame_idx: int
    t: float

    def __post_init__(self) -> None:
        if self.frame_idx < 0:
            raise ParamError(f"frame_idx must be >= 0, got {self.frame_idx}")


@dataclass(frozen=True)
class Flight:
    """One flight: who flew it, over which region, with which camera, from when.

    This is the content of ``flight.json`` in a flight directory.

    Parameters
    ----------
    id : str
        Unique flight id (the store's key; ingest is idempotent by it).
    drone : str
        The drone's name or serial.
    region : Region
        The region whose local frame the flight is processed in.
    camera : Intrinsics
        The camera's intrinsics (from a field of view or an OpenCV calibration).
    start_t : float
        Unix time (UTC seconds) of video frame 0.
    fps : float
        The video's frame rate (0 when unknown, e.g. for a photo set).
    telemetry_offset_s : float
        Added to telemetry times to put them on the video clock. A DJI SRT
        starts with the video, so it is 0 there; a flight-log CSV may start
        before take-off.
    """

    id: str
    drone: str
    region: Region
    camera: Intrinsics
    start_t: float
    fps: float = 0.0
    telemetry_offset_s: float = 0.0
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.id or any(c in self.id for c in "/\\\0"):
            raise ParamError(f"flight id must be non-empty without '/' or '\\\\', got {self.id!r}")
        if not np.isfinite(self.start_t):
            raise ParamError(f"flight start_t must be a finite Unix time, got {self.start_t!r}")
        if not (np.isfinite(self.fps) and self.fps >= 0):
            raise ParamError(f"flight fps must be >= 0, got {self.fps!r}")

    def to_dict(self) -> dict[str, Any]:
        """The JSON form written to ``flight.json``."""
        d: dict[str, Any] = {
            "id": self.id,
            "drone": self.drone,
            "region": self.region.to_dict(),
            "camera": self.camera.to_dict(),
            "start_t": self.start_t,
            "fps": self.fps,
            "telemetry_offset_s": self.telemetry_offset_s,
        }
        if self.extra:
            d["extra"] = dict(self.extra)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "flight.json") -> Flight:
        """Inverse of :meth:`to_dict`; errors name ``source`` and the bad field."""
        from skyquery.errors import FlightFormatError

        for key in ("id", "region", "camera", "start_t"):
            if key not in d:
                raise FlightFormatError(f"{source}: expected a {key!r} field, found none")
        try:
            region = Region.from_dict(d["region"])
            camera = Intrinsics.from_dict(d["camera"])
            return cls(
                id=str(d["id"]),
                drone=str(d.get("drone", "")),
                region=region,
                camera=camera,
                start_t=float(d["start_t"]),
                fps=float(d.get("fps", 0.0)),
                telemetry_offset_s=float(d.get("telemetry_offset_s", 0.0)),
                extra=dict(d.get("extra", {})),
            )
        except (TypeError, ValueError) as e:
            raise FlightFormatError(f"{source}: {e}") from e
