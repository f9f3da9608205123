"""The region frame: an anchor lon/lat and a local metric CRS around it.

Inside SkyQuery every position is in a region's local frame: x east, y north,
in metres, with the origin at the region's anchor. The frame is a local
azimuthal-equidistant projection built by pyproj, so distances near the anchor
are true to well under a millimetre per 100 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt
from pyproj import CRS, Transformer

from skyquery.arrays import FloatArray
from skyquery.errors import GeoError


@dataclass(frozen=True)
class Region:
    """A named area with a local metric frame anchored at ``(anchor_lon, anchor_lat)``.

    Parameters
    ----------
    name : str
        The region's id in the store.
    anchor_lon, anchor_lat : float
        WGS84 degrees of the local origin.

    Examples
    --------
    >>> r = Region("demo", anchor_lon=8.68, anchor_lat=50.11)
    >>> x, y = r.to_local([8.68], [50.11])
    >>> float(abs(x[0])) < 1e-6 and float(abs(y[0])) < 1e-6
    True
    """

    name: str
    anchor_lon: float
    anchor_lat: float

    def __post_init__(self) -> None:
        if not self.name:
            raise GeoError("Region name must be a non-empty string, got ''")
        lon, lat = float(self.anchor_lon), float(self.anchor_lat)
        if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
            raise GeoError(f"Region anchor_lon must be in [-180, 180], got {self.anchor_lon!r}")
        if not (math.isfinite(lat) and -90.0 < lat < 90.0):
            raise GeoError(f"Region anchor_lat must be in (-90, 90), got {self.anchor_lat!r}")

    @cached_property
    def crs(self) -> CRS:
        """The local azimuthal-equidistant CRS (x east, y north, metres)."""
        return CRS.from_proj4(
            f"+proj=aeqd +lat_0={self.anchor_lat!r} +lon_0={self.anchor_lon!r} "
            "+x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs"
        )

    @cached_property
    def _to_local(self) -> Transformer:
        return Transformer.from_crs("EPSG:4326", self.crs, always_xy=True)

    @cached_property
    def _to_lonlat(self) -> Transformer:
        return Transformer.from_crs(self.crs, "EPSG:4326", always_xy=True)

    def to_local(self, lon: npt.ArrayLike, lat: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Convert WGS84 degrees to local metres (vectorised)."""
        lon_a = np.asarray(lon, dtype=np.float64)
        lat_a = np.asarray(lat, dtype=np.float64)
        if lon_a.shape != lat_a.shape:
            raise GeoError(f"lon and lat must have one shape, got {lon_a.shape} and {lat_a.shape}")
        x, y = self._to_local.transform(lon_a, lat_a)
        return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)

    def to_lonlat(self, x_m: npt.ArrayLike, y_m: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Convert local metres to WGS84 degrees (vectorised)."""
        x_a = np.asarray(x_m, dtype=np.float64)
        y_a = np.asarray(y_m, dtype=np.float64)
        if x_a.shape != y_a.shape:
            raise GeoError(f"x and y must have one shape, got {x_a.shape} and {y_a.shape}")
        lon, lat = self._to_lonlat.transform(x_a, y_a)
        return np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form used in flight.json and the store."""
        return {"name": self.name, "lon": self.anchor_lon, "lat": self.anchor_lat}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Region:
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(str(d.get("name", "default")), float(d["lon"]), float(d["lat"]))
        except (KeyError, TypeError, ValueError) as e:
            raise GeoError(f"region must have numeric 'lon' and 'lat', got {d!r}") from e


def yaw_deg_cw_north_to_rad_ccw_east(yaw_deg: npt.ArrayLike) -> FloatArray:
    """DJI/MAVLink yaw (degrees clockwise from north) to the internal heading.

    The internal heading is the paper's alpha: radians counter-clockwise from
    east, wrapped to ``(-pi, pi]``. NaN (unknown) stays NaN.
    """
    a = np.radians(90.0 - np.asarray(yaw_deg, dtype=np.float64))
    return np.asarray(wrap_angle_rad(a), dtype=np.float64)


def yaw_rad_ccw_east_to_deg_cw_north(yaw_rad: npt.ArrayLike) -> FloatArray:
    """Inverse of :func:`yaw_deg_cw_north_to_rad_ccw_east`, wrapped to ``[0, 360)``."""
    d = 90.0 - np.degrees(np.asarray(yaw_rad, dtype=np.float64))
    return np.asarray(np.mod(d, 360.0), dtype=np.float64)


def wrap_angle_rad(a: npt.ArrayLike) -> FloatArray:
    """Wrap radians to ``(-pi, pi]``."""
    a_arr = np.asarray(a, dtype=np.float64)
    w = np.mod(a_arr + np.pi, 2.0 * np.pi) - np.pi
    w = np.where(w == -np.pi, np.pi, w)
    return np.asarray(w, dtype=np.float64)
