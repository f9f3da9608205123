"""Flights the server shows from their directories, not from the store.

The closed loop with video off (the demo's default) flies real MAVLink missions and writes a
flight directory per landing (``flight.json``, ``telemetry.csv``, the simulator's
``groundtruth/``), but no video, so nothing goes into the store's ``flights`` table. The
server still lists those flights, as they land, beside the stored ones: :class:`FlightDirs`
reads each directory once and serves it as a ``Flight`` (``docs/api.md``) with
``media_kind: "none"`` and no thumbnail (``thumbnail_url: null``), its telemetry track, and
as footprints the simulator's true ground footprints (the ones the loop's engine used), at
most one per second of flight.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from skyquery.errors import NotFoundError
from skyquery.flight.groundtruth import groundtruth_dir, read_footprints, read_poses
from skyquery.flight.io import read_flight_dir
from skyquery.server.names import check_name

#: The most footprints served per second of flight.
FOOTPRINTS_PER_S = 1.0


@dataclass(frozen=True)
class DirFlight:
    """One flight directory, read: its ``Flight`` JSON, track and footprints (GeoJSON)."""

    json: dict[str, Any]
    track: dict[str, Any]
    footprints: dict[str, Any]


def read_dir_flight(folder: Path) -> DirFlight:
    """Read a flight directory without media into a :class:`DirFlight`."""
    fd = read_flight_dir(folder, require_media=False)
    f, tel = fd.flight, fd.telemetry
    fid = check_name(f.id, "flight")
    t = np.asarray(tel.t, dtype=np.float64) + f.telemetry_offset_s
    coords = [[float(a), float(b)] for a, b in zip(tel.lon, tel.lat, strict=True)]
    track = {"type": "FeatureCollection", "features": [{
        "type": "Feature", "geometry": {"type": "LineString", "coordinates": coords},
        "properties": {"flight_id": fid, "start_t": float(t[0]), "end_t": float(t[-1]),
                       "samples": len(t)}}]}  # fmt: skip
    feats: list[dict[str, Any]] = []
    n_frames = 0
    gt = groundtruth_dir(folder)
    if gt.is_dir():
        foot = read_footprints(gt)
        poses = read_poses(gt)
        n_frames = len(foot)
        t_of = dict(zip(poses.frame_idx.tolist(), poses.t.tolist(), strict=True))
        last_t = -np.inf
        for k in range(n_frames):
            idx = int(foot.frame_idx[k])
            tk = t_of.get(idx)
            if tk is not None:
                if tk - last_t < 1.0 / FOOTPRINTS_PER_S:
                    continue
                last_t = tk
            xy = foot.corners_m[k]
            lon, lat = f.region.to_lonlat(xy[:, 0], xy[:, 1])
            ring = [[float(a), float(b)] for a, b in zip(lon, lat, strict=True)]
            feats.append({"type": "Feature",
                          "geometry": {"type": "Polygon", "coordinates": [[*ring, ring[0]]]},
                          "properties": {"flight_id": fid, "frame_idx": idx,
                                         "t": tk, "align_quality": None}})  # fmt: skip
    base = f"/api/flights/{fid}"
    duration = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    cam = f.camera
    flight = {
        "id": fid, "drone": f.drone, "region": f.region.name, "start_t": float(f.start_t),
        "duration_s": duration, "frame_count": n_frames, "fps": float(f.fps),
        "width_px": int(cam.width_px), "height_px": int(cam.height_px), "media_kind": fd.media_kind,
        "aligned_frames": n_frames, "thumbnail_url": None,
        "track_url": f"{base}/track.geojson", "footprints_url": f"{base}/footprints.geojson",
    }  # fmt: skip
    return DirFlight(flight, track, {"type": "FeatureCollection", "features": feats})


class FlightDirs:
    """The flight directories the server shows beside the store's flights (thread-safe).

    Examples
    --------
    >>> dirs = FlightDirs()
    >>> dirs.list()
    []
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._flights: dict[str, DirFlight] = {}

    def add(self, folder: Path) -> dict[str, Any]:
        """Read ``folder`` and show it; its ``Flight`` JSON (a re-add replaces it)."""
        fl = read_dir_flight(Path(folder))
        with self._lock:
            self._flights[fl.json["id"]] = fl
        return fl.json

    def list(self) -> list[dict[str, Any]]:
        """Every flight's JSON, by start time."""
        with self._lock:
            items = list(self._flights.values())
        return [f.json for f in sorted(items, key=lambda f: (f.json["start_t"], f.json["id"]))]

    def get(self, flight_id: str) -> DirFlight:
        """One flight; NotFoundError when there is none."""
        with self._lock:
            fl = self._flights.get(flight_id)
        if fl is None:
            raise NotFoundError(f"expected a flight {flight_id!r}, found none")
        return fl

    def __contains__(self, flight_id: object) -> bool:
        with self._lock:
            return flight_id in self._flights
