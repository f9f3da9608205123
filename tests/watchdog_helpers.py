"""Jobs for the routing watchdog's tests, importable by name in its worker process."""

from __future__ import annotations

import os
import threading

#: Held by a thread of the test process while a job that takes it runs elsewhere.
LOCK = threading.Lock()


def echo(x: object) -> object:
    return x


def spin() -> int:
    while True:  # a search that never returns, like OR-Tools' stuck operator
        pass


def boom() -> int:
    raise ValueError("inside the worker")


def die() -> int:
    os._exit(3)


def under_lock() -> int:
    """42 if ``LOCK`` can be taken in this process within 2 s, else -1."""
    if not LOCK.acquire(timeout=2.0):
        return -1
    LOCK.release()
    return 42
