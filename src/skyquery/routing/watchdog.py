"""Run a search in a forked child with a hard deadline, for back ends that can hang.

OR-Tools' routing search can loop forever inside one local-search operator
(``BaseInactiveNodeToPathOperator::MakeOneNeighbor``), with the GIL held and past its own
time limit (the instances where it did: ``docs/routing.md``). A thread cannot interrupt
that loop, so the search runs in a forked child that is killed at the deadline. The loop
re-routes on every landing and must not freeze.

Where ``os.fork`` does not exist (Windows) the function runs in-process, unguarded.
"""

from __future__ import annotations

import logging
import os
import pickle
import select
import signal
import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

log = logging.getLogger(__name__)


def run_with_deadline(fn: Callable[[], T], deadline_s: float) -> T | None:
    """``fn()`` in a forked child; its result, or None if it ran past ``deadline_s``.

    The result travels back pickled through a pipe. A child that raises, dies or
    overruns is reported once in the log and gives None; the child is killed and reaped.

    >>> run_with_deadline(lambda: 6 * 7, 5.0)
    42
    """
    if not hasattr(os, "fork"):  # pragma: no cover - Windows
        return fn()
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: run, send, and leave without running the parent's cleanup
        code = 1
        try:
            os.close(r)
            data = pickle.dumps(fn(), protocol=pickle.HIGHEST_PROTOCOL)
            view = memoryview(data)
            while view:
                view = view[os.write(w, view) :]
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    chunks: list[bytes] = []
    end = time.monotonic() + deadline_s
    timed_out = False
    try:
        while True:
            left = end - time.monotonic()
            if left <= 0:
                timed_out = True
                break
            ready, _, _ = select.select([r], [], [], left)
            if not ready:
                continue
            chunk = os.read(r, 1 << 20)
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        os.close(r)
        if timed_out:
            os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
    if timed_out:
        log.warning("a routing search ran past its %.2f s deadline and was stopped", deadline_s)
        return None
    if not os.WIFEXITED(status) or os.WEXITSTATUS(status) != 0 or not chunks:
        log.warning("a routing search failed in its child process (status %d)", status)
        return None
    out: T = pickle.loads(b"".join(chunks))
    return out
