"""The in-process event hub: drone states, new dataframe rows and job progress, live.

The fleet controller and the closed loop (and, until they exist, the tests) publish into an
:class:`EventHub` from any thread; each WebSocket client holds a :class:`Subscription`, an
asyncio queue fed thread-safely on the client's event loop. The hub also keeps the latest
state of every drone and each drone's mission log, which the REST routes serve.

Events are plain JSON objects with a ``type`` (``docs/api.md``)::

    {"type": "drone", "drone": {...}}                     DroneState.to_json()
    {"type": "rows", "program": ..., "dataframe": ..., "rows": n, "new_rows": k, "t": ...}
    {"type": "job", "job": {...}}

A subscriber that falls :data:`QUEUE_SIZE` events behind loses the oldest: a slow browser
never holds up a publisher.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import threading
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from skyquery.errors import ParamError
from skyquery.server.names import check_name

#: Events a subscriber may fall behind before the oldest are dropped.
QUEUE_SIZE = 1000
#: Mission-log entries kept per drone.
LOG_SIZE = 1000


@dataclass(frozen=True)
class DroneState:
    """One drone's latest state, as the fleet reports it.

    Parameters
    ----------
    id : str
        The drone's name (a safe name).
    state : str
        The mission state (``idle``, ``takeoff``, ``waypoints``, ``return``, ``landing``,
        ``charging``, ``upload``, ...): free text from the fleet's state machine.
    t : float
        Unix seconds of the report.
    lon, lat : float
        WGS84 position.
    alt_m : float
        Height above the take-off point.
    yaw_deg : float
        Heading, degrees clockwise from north (as MAVLink reports it).
    battery_frac : float
        Battery left, 0..1.
    route_lonlat : sequence of (lon, lat)
        The planned route, in order (empty when none).
    """

    id: str
    state: str
    t: float
    lon: float
    lat: float
    alt_m: float = 0.0
    yaw_deg: float = 0.0
    battery_frac: float = 1.0
    route_lonlat: Sequence[tuple[float, float]] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        check_name(self.id, "drone")
        if not self.state:
            raise ParamError(f"expected a mission state for drone {self.id!r}, got ''")
        nums = {"t": self.t, "lon": self.lon, "lat": self.lat, "alt_m": self.alt_m,
                "yaw_deg": self.yaw_deg, "battery_frac": self.battery_frac}  # fmt: skip
        bad = [k for k, v in nums.items() if not math.isfinite(float(v))]
        if bad:
            raise ParamError(
                f"expected finite numbers for drone {self.id!r}, got {bad[0]}={nums[bad[0]]}"
            )
        if not (-180.0 <= self.lon <= 180.0 and -90.0 <= self.lat <= 90.0):
            raise ParamError(
                f"expected lon in [-180, 180] and lat in [-90, 90] for drone {self.id!r}, "
                f"got ({self.lon}, {self.lat})"
            )
        if not 0.0 <= self.battery_frac <= 1.0:
            raise ParamError(
                f"expected battery_frac in [0, 1] for drone {self.id!r}, got {self.battery_frac}"
            )
        route = tuple((float(a), float(b)) for a, b in self.route_lonlat)
        object.__setattr__(self, "route_lonlat", route)

    def to_json(self) -> dict[str, Any]:
        """The drone as the API shows it (``Drone`` in ``docs/api.md``)."""
        return {
            "id": self.id,
            "state": self.state,
            "t": self.t,
            "lon": self.lon,
            "lat": self.lat,
            "alt_m": self.alt_m,
            "yaw_deg": self.yaw_deg,
            "battery_frac": self.battery_frac,
            "route": [list(p) for p in self.route_lonlat],
        }


class Subscription:
    """One client's queue of events; iterate with ``await sub.get()``."""

    def __init__(self, hub: EventHub, loop: asyncio.AbstractEventLoop) -> None:
        self._hub = hub
        self._loop = loop
        self.queue: asyncio.Queue[dict[str, Any]] = asyncio.Queue(maxsize=QUEUE_SIZE)
        self.dropped = 0

    def _put(self, event: dict[str, Any]) -> None:  # on the subscriber's loop
        if self.queue.full():
            with contextlib.suppress(asyncio.QueueEmpty):
                self.queue.get_nowait()
            self.dropped += 1
        self.queue.put_nowait(event)

    def offer(self, event: dict[str, Any]) -> None:
        """Queue ``event`` from any thread."""
        with contextlib.suppress(RuntimeError):  # the client's loop has closed
            self._loop.call_soon_threadsafe(self._put, event)

    async def get(self) -> dict[str, Any]:
        """The next event."""
        return await self.queue.get()

    def close(self) -> None:
        """Stop receiving events."""
        self._hub.unsubscribe(self)


class EventHub:
    """Publish live events from any thread; serve them to every subscriber.

    Examples
    --------
    >>> hub = EventHub()
    >>> hub.publish_drone(DroneState("d1", "takeoff", 1.7e9, 8.68, 50.11))
    >>> [d.state for d in hub.drones()]
    ['takeoff']
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subs: list[Subscription] = []
        self._drones: dict[str, DroneState] = {}
        self._logs: dict[str, deque[dict[str, Any]]] = {}

    # ----- subscribers -------------------------------------------------------------
    def subscribe(self, loop: asyncio.AbstractEventLoop | None = None) -> Subscription:
        """A new subscription on ``loop`` (default: the running loop)."""
        sub = Subscription(self, loop or asyncio.get_running_loop())
        with self._lock:
            self._subs.append(sub)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        """Drop ``sub`` (no error when it is gone already)."""
        with self._lock:
            if sub in self._subs:
                self._subs.remove(sub)

    @property
    def n_subscribers(self) -> int:
        """How many clients are listening."""
        with self._lock:
            return len(self._subs)

    def publish(self, event: dict[str, Any]) -> None:
        """Send ``event`` (a JSON object with a ``type``) to every subscriber."""
        if not isinstance(event.get("type"), str):
            raise ParamError(f"expected an event with a 'type', got keys {sorted(event)}")
        with self._lock:
            subs = list(self._subs)
        for sub in subs:
            sub.offer(event)

    # ----- typed events ------------------------------------------------------------
    def publish_drone(self, drone: DroneState) -> None:
        """Record ``drone``'s state (a new state also goes to its log) and publish it."""
        with self._lock:
            prev = self._drones.get(drone.id)
            self._drones[drone.id] = drone
            log = self._logs.setdefault(drone.id, deque(maxlen=LOG_SIZE))
            if prev is None or prev.state != drone.state:
                log.append({"t": drone.t, "state": drone.state, "message": f"state {drone.state}"})
        self.publish({"type": "drone", "drone": drone.to_json()})

    def log_drone(self, drone_id: str, t: float, state: str, message: str) -> None:
        """Add a line to a drone's mission log (a waypoint reached, a landing's error)."""
        check_name(drone_id, "drone")
        with self._lock:
            self._logs.setdefault(drone_id, deque(maxlen=LOG_SIZE)).append(
                {"t": float(t), "state": state, "message": message}
            )

    def publish_rows(
        self, program: str, dataframe: str, rows: int, new_rows: int, t: float | None
    ) -> None:
        """Say that a program's dataframe now has ``rows`` rows, ``new_rows`` of them new."""
        self.publish({"type": "rows", "program": program, "dataframe": dataframe,
                      "rows": int(rows), "new_rows": int(new_rows), "t": t})  # fmt: skip

    def publish_job(self, job: dict[str, Any]) -> None:
        """Send a job's progress (``Job`` in ``docs/api.md``)."""
        self.publish({"type": "job", "job": job})

    # ----- state ----------------------------------------------------------------------
    def drones(self) -> list[DroneState]:
        """Every drone's latest state, by id."""
        with self._lock:
            return [self._drones[k] for k in sorted(self._drones)]

    def drone(self, drone_id: str) -> DroneState | None:
        """One drone's latest state, or None."""
        with self._lock:
            return self._drones.get(drone_id)

    def drone_log(self, drone_id: str) -> list[dict[str, Any]]:
        """A drone's mission log, oldest first."""
        with self._lock:
            return list(self._logs.get(drone_id, ()))
