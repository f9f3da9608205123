"""The simulated clock that every vehicle, controller and timeout of a fleet run reads.

A :class:`SimClock` gives simulated Unix seconds (:meth:`SimClock.now_s`). It runs in one of
two ways:

* **accelerated real time** (``speedup`` > 0): simulated time runs ``speedup`` times as
  fast as the wall clock, so a 10-minute mission takes 30 s of wall time at 20x. Vehicle
  servers step their physics up to ``now_s()``; controllers sleep and wait with
  :meth:`SimClock.sleep` and :meth:`SimClock.real_s`, so a timeout of 5 s means 5 simulated
  seconds whatever the speed-up.
* **manual stepping** (``speedup=None``): time stands still until :meth:`SimClock.advance`
  moves it, for in-process loops (the landing controller's closed loop) that step the
  vehicle themselves and must be exactly repeatable.

The clock is thread-safe: one clock is shared by all the vehicles of a run.
"""

from __future__ import annotations

import math
import threading
import time

from skyquery.errors import ParamError

#: The simulated start time when none is given: 2026-01-01 12:00 UTC.
DEFAULT_START_S = 1767268800.0
#: The shortest wall time any timeout lasts. Sockets, schedulers and other threads are
#: slow in real time, whatever the speed-up: at 50x a 5 s timeout would be 0.1 s of wall
#: time, less than a loaded machine may take to answer. Six vehicles and six controllers in
#: one Python process on 2 cores were measured to stall for up to 2 s now and then.
MIN_TIMEOUT_WALL_S = 2.0


class SimClock:
    """Simulated Unix time, accelerated from the wall clock or stepped by hand.

    Parameters
    ----------
    speedup : float or None
        Simulated seconds per wall second (1 = real time); None for manual stepping.
    start_s : float or None
        The simulated Unix time at creation; None (the default) takes the wall clock's, so
        that at speed-up 1 simulated time is real time and two processes agree on it.

    Examples
    --------
    >>> c = SimClock(None, start_s=100.0)
    >>> c.advance(2.5)
    >>> c.now_s()
    102.5
    """

    def __init__(self, speedup: float | None = 1.0, *, start_s: float | None = None) -> None:
        if start_s is None:
            start_s = time.time()
        if speedup is not None and not (math.isfinite(speedup) and 0.0 < speedup <= 1000.0):
            raise ParamError(f"expected a clock speed-up in (0, 1000], got {speedup!r}")
        if not math.isfinite(start_s):
            raise ParamError(f"expected a finite clock start time, got {start_s!r}")
        self._speedup = speedup
        self._start_s = float(start_s)
        self._wall0 = time.monotonic()
        self._manual_s = float(start_s)
        self._lock = threading.Lock()

    @property
    def speedup(self) -> float | None:
        """Simulated seconds per wall second, or None for a manually stepped clock."""
        return self._speedup

    @property
    def manual(self) -> bool:
        """Whether time moves only through :meth:`advance`."""
        return self._speedup is None

    @property
    def start_s(self) -> float:
        """The simulated Unix time at creation."""
        return self._start_s

    def now_s(self) -> float:
        """The simulated time, in Unix seconds."""
        if self._speedup is None:
            with self._lock:
                return self._manual_s
        return self._start_s + (time.monotonic() - self._wall0) * self._speedup

    def elapsed_s(self) -> float:
        """Simulated seconds since the clock was made."""
        return self.now_s() - self._start_s

    def advance(self, dt_s: float) -> None:
        """Move a manual clock forward by ``dt_s`` simulated seconds."""
        if self._speedup is not None:
            raise ParamError("only a manual clock (speedup=None) can be advanced by hand")
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ParamError(f"expected a clock step >= 0 s, got {dt_s!r}")
        with self._lock:
            self._manual_s += dt_s

    def real_s(self, sim_s: float) -> float:
        """Wall seconds that ``sim_s`` simulated seconds take (0 for a manual clock)."""
        if self._speedup is None:
            return 0.0
        return max(sim_s, 0.0) / self._speedup

    def deadline(self, timeout_s: float) -> Deadline:
        """A :class:`Deadline` ``timeout_s`` simulated seconds from now."""
        return Deadline(self, timeout_s)

    def sleep(self, sim_s: float) -> None:
        """Wait ``sim_s`` simulated seconds (a manual clock advances by it instead)."""
        if self._speedup is None:
            self.advance(max(sim_s, 0.0))
        else:
            time.sleep(self.real_s(sim_s))


class Deadline:
    """A timeout in simulated seconds that also lasts at least :data:`MIN_TIMEOUT_WALL_S`.

    On a manual clock only simulated time counts (nothing else moves it).

    Examples
    --------
    >>> c = SimClock(None, start_s=0.0)
    >>> d = c.deadline(5.0)
    >>> d.expired()
    False
    >>> c.advance(5.0)
    >>> d.expired()
    True
    """

    def __init__(self, clock: SimClock, timeout_s: float) -> None:
        self.clock = clock
        self.timeout_s = float(timeout_s)
        self._sim_end = clock.now_s() + self.timeout_s
        self._wall_end = time.monotonic() + (0.0 if clock.manual else MIN_TIMEOUT_WALL_S)

    def expired(self) -> bool:
        """Whether both the simulated timeout and the wall-time floor have passed."""
        return self.clock.now_s() >= self._sim_end and time.monotonic() >= self._wall_end

    def remaining_real_s(self) -> float:
        """Wall seconds left (at least 0), for a blocking wait."""
        sim_left = self.clock.real_s(self._sim_end - self.clock.now_s())
        return max(sim_left, self._wall_end - time.monotonic(), 0.0)
