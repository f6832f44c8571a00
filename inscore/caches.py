"""A thread-safe least-recently-used cache bounded by bytes and entries, for results that
depend on a model only (covariance parts shared by every run of that model)."""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any

__all__ = ["ByteLRU"]


class ByteLRU:
    """``get``/``put`` by key; an entry larger than half of ``max_bytes`` is not kept, and the
    oldest entries go once there are more than ``max_entries`` or ``max_bytes`` in all."""

    def __init__(self, max_bytes: int, max_entries: int) -> None:
        self.max_bytes = int(max_bytes)
        self.max_entries = int(max_entries)
        self._items: OrderedDict[Any, tuple[Any, int]] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key) -> Any:
        """The value of ``key`` (now the most recent), or ``None``."""
        with self._lock:
            hit = self._items.get(key)
            if hit is None:
                return None
            self._items.move_to_end(key)
            return hit[0]

    def put(self, key, value, nbytes: int) -> None:
        """Keep ``value`` (of ``nbytes``) under ``key`` if it fits."""
        if nbytes > self.max_bytes // 2:
            return
        with self._lock:
            self._items[key] = (value, int(nbytes))
            self._items.move_to_end(key)
            while len(self._items) > self.max_entries or sum(
                    n for _, n in self._items.values()) > self.max_bytes:
                self._items.popitem(last=False)

    def clear(self) -> None:
        """Forget everything."""
        with self._lock:
            self._items.clear()

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)
