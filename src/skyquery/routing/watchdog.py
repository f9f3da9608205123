"""Run a search in a separate worker process with a hard deadline, for back ends that can hang.

OR-Tools' routing search can loop forever inside one local-search operator
(``BaseInactiveNodeToPathOperator::MakeOneNeighbor``), with the GIL held and past its own
time limit (the instances where it did: ``docs/routing.md``). A thread cannot interrupt
that loop, so the search runs in another process that is killed at the deadline. The loop
re-routes on every landing and must not freeze.

The worker is an exec'd interpreter (``python -m skyquery.routing.search_worker``), never
a bare ``fork`` of the caller: a fork of a process with other threads (the server's, a
test runner's, a thread pool's) copies their held locks into a child that then waits on
them forever. Workers are kept in a small pool and reused, so a search pays for the
interpreter start (about half a second, numpy and OR-Tools imported) only the first time
and after a worker was killed.

The function and its arguments travel pickled, so ``fn`` must be importable by name (a
module-level function, or a :func:`functools.partial` of one); the result travels back
pickled. Frames on the pipes are an 8-byte little-endian length and a pickle.
"""

from __future__ import annotations

import atexit
import logging
import os
import pickle
import select
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import IO, TypeVar

T = TypeVar("T")

log = logging.getLogger(__name__)

#: How long a new worker may take to start and import its modules before the call gives up.
START_TIMEOUT_S = 120.0

#: A frame's header: the length of the pickle that follows (read by the worker too).
HEADER = struct.Struct("<Q")


class _Worker:
    """One exec'd worker process and the two ends of its pipes."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "skyquery.routing.search_worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            close_fds=True,
        )
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.stdin: IO[bytes] = self.proc.stdin
        self.fd_out = self.proc.stdout.fileno()
        # The worker's import path is the caller's, so that ``fn`` unpickles by name there.
        send_frame(self.stdin, pickle.dumps(list(sys.path)))
        ready = self.read_frame(time.monotonic() + START_TIMEOUT_S)
        if ready != "ready":
            self.kill()
            raise RuntimeError(f"the routing worker did not start: expected 'ready', got {ready!r}")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def read_frame(self, end: float) -> object:
        """The next frame's object; TimeoutError past ``end``, EOFError if the worker died."""
        head = self._read_exact(HEADER.size, end)
        (n,) = HEADER.unpack(head)
        return pickle.loads(self._read_exact(n, end))

    def _read_exact(self, n: int, end: float) -> bytes:
        chunks: list[bytes] = []
        while n > 0:
            left = end - time.monotonic()
            if left <= 0:
                raise TimeoutError
            ready, _, _ = select.select([self.fd_out], [], [], left)
            if not ready:
                continue
            chunk = os.read(self.fd_out, min(n, 1 << 20))
            if not chunk:
                raise EOFError
            chunks.append(chunk)
            n -= len(chunk)
        return b"".join(chunks)

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait()
        self.stdin.close()
        assert self.proc.stdout is not None
        self.proc.stdout.close()


def send_frame(stream: IO[bytes], data: bytes) -> None:
    """Write a pickle behind its length, and flush."""
    stream.write(HEADER.pack(len(data)))
    stream.write(data)
    stream.flush()


_idle: list[_Worker] = []
_idle_lock = threading.Lock()


def _take_worker() -> _Worker:
    with _idle_lock:
        while _idle:
            w = _idle.pop()
            if w.alive():
                return w
            w.kill()
    return _Worker()


def _give_back(w: _Worker) -> None:
    with _idle_lock:
        _idle.append(w)


@atexit.register
def shutdown_workers() -> None:
    """Stop every idle worker (at exit, or to free their memory)."""
    with _idle_lock:
        while _idle:
            _idle.pop().kill()


def run_with_deadline(fn: Callable[[], T], deadline_s: float) -> T | None:
    """``fn()`` in a worker process; its result, or None if it ran past ``deadline_s``.

    The deadline counts from the moment the job reaches a started worker. A job that
    raises, a worker that dies, and an overrun are each reported once in the log and give
    None; an overrunning or dead worker is killed and reaped, a healthy one is reused.

    >>> import operator, functools
    >>> run_with_deadline(functools.partial(operator.mul, 6, 7), 5.0)
    42
    """
    job = pickle.dumps(fn, protocol=pickle.HIGHEST_PROTOCOL)  # a lambda fails here, clearly
    w = _take_worker()
    try:
        send_frame(w.stdin, job)
        reply = w.read_frame(time.monotonic() + deadline_s)
    except TimeoutError:
        w.kill()
        log.warning("a routing search ran past its %.2f s deadline and was stopped", deadline_s)
        return None
    except (EOFError, BrokenPipeError):
        w.kill()
        log.warning("a routing search's worker process died (exit status %s)", w.proc.returncode)
        return None
    except BaseException:
        w.kill()  # e.g. a KeyboardInterrupt: leave no half-read pipe behind
        raise
    _give_back(w)
    assert isinstance(reply, tuple) and len(reply) == 2
    kind, value = reply
    if kind == "error":
        log.warning("a routing search failed in its worker process: %s", value)
        return None
    out: T = value
    return out
