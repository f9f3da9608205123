"""A small thread-safe LRU cache for what the server derives from the store (tiles, frames)."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any, TypeVar

V = TypeVar("V")


class LRUCache:
    """Values by key, the least recently used dropped past ``size``.

    ``make`` runs outside the lock, so two threads may both build a missing value (the
    later one wins); a read never waits on another thread's build.

    Examples
    --------
    >>> c = LRUCache(2)
    >>> c.get("a", lambda: 1), c.get("a", lambda: 2)
    (1, 1)
    """

    def __init__(self, size: int) -> None:
        self._lock = threading.Lock()
        self._items: OrderedDict[Hashable, Any] = OrderedDict()
        self._size = size

    def get(self, key: Hashable, make: Callable[[], V]) -> V:
        """The value at ``key``, made with ``make()`` when missing."""
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        value = make()
        with self._lock:
            self._items[key] = value
            while len(self._items) > self._size:
                self._items.popitem(last=False)
        return value

    def clear(self) -> None:
        """Forget every value."""
        with self._lock:
            self._items.clear()
