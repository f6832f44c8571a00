"""The engine's caches and the one memory budget they share.

Every cache of the process is a :class:`ByteLRU` (or a function cache made by
:func:`sized_lru_cache`) registered with :data:`MEMORY`, the process's :class:`MemoryBudget`,
under a name. The budget knows the bytes each cache holds and can evict from any of them.

* Used alone (the CLI, a notebook) the budget has no limit: each cache keeps its own default
  size (``max_bytes``) and nothing else is bounded.
* With a limit (:meth:`MemoryBudget.set_limit`; the dashboard's server sets
  ``--memory-budget`` in each worker process) the caches share it instead of each having its
  own size: a new entry evicts the least recently used entries of any cache until everything
  fits, and the long runs the process holds count against it too: a caller
  :meth:`~MemoryBudget.reserve`\\ s a run's estimated bytes before it starts (refused, with
  the bytes free, when they do not fit) and :meth:`~Reservation.hold`\\ s them for as long as
  the run's result is alive. Caches give way to runs (they are evicted to make room), runs
  never to caches.

The accounting is an upper bound: a cached array that a held run also references is counted
twice, so the process's real memory stays under the budget by at least that overlap.
"""

from __future__ import annotations

import functools
import gc
import re
import threading
import time
import weakref
from collections import OrderedDict
from collections.abc import Iterable
from typing import Any

__all__ = ["MEMORY", "BudgetExceeded", "ByteLRU", "MemoryBudget", "Reservation", "nbytes_of", "parse_bytes",
           "sized_lru_cache"]

#: Under a limit, the largest entry a cache keeps is this fraction of the limit.
ENTRY_FRACTION = 0.25
#: s between the garbage collections a refused reservation runs before it gives up.
COLLECT_INTERVAL = 1.0


class BudgetExceeded(MemoryError):
    """A reservation that does not fit: ``needed`` and ``free`` bytes (``free`` for runs now)."""

    def __init__(self, needed: int, free: int) -> None:
        super().__init__(f"needs {needed} bytes, {free} free")
        self.needed, self.free = int(needed), int(free)


class MemoryBudget:
    """The bytes one process may hold in its caches and its runs (see the module docstring).

    ``limit`` is ``None`` (no limit: each cache keeps its own default size) or bytes.
    Thread-safe. Lock order: the budget's lock, then a cache's own.
    """

    def __init__(self, limit: int | None = None) -> None:
        self.limit = None if limit is None else int(limit)
        self._lock = threading.RLock()
        self._caches: weakref.WeakSet = weakref.WeakSet()
        self._held: dict[int, tuple[str, int]] = {}  # reservation id -> (what, bytes)
        self._ids = iter(range(1, 2**62))
        self._collected = -COLLECT_INTERVAL

    # -- the limit ------------------------------------------------------------------------
    def set_limit(self, limit: int | None) -> None:
        """Set (bytes) or remove (``None``) the limit; the caches are trimmed to it now."""
        with self._lock:
            self.limit = None if limit is None else max(0, int(limit))
            self._make_room(0)

    def entry_limit(self, own_max: int) -> int:
        """The largest entry a cache whose own size is ``own_max`` may keep: half of its own
        size without a limit, :data:`ENTRY_FRACTION` of the limit with one."""
        if self.limit is None:
            return own_max // 2
        return int(self.limit * ENTRY_FRACTION)

    # -- what is held ---------------------------------------------------------------------
    def register(self, cache) -> None:
        """Count ``cache`` (a :class:`ByteLRU`, or any object with ``name``, ``nbytes``,
        ``oldest_use()`` and ``evict_oldest()``) in this budget (kept by a weak reference)."""
        with self._lock:
            self._caches.add(cache)

    def cache_bytes(self) -> int:
        """Bytes held by every registered cache."""
        return sum(c.nbytes for c in list(self._caches))

    def run_bytes(self) -> int:
        """Bytes reserved or held for runs."""
        with self._lock:
            return sum(n for _, n in self._held.values())

    def free_for_runs(self) -> int | None:
        """Bytes a new run may still reserve now (caches give way); ``None`` without a limit."""
        with self._lock:
            return None if self.limit is None else max(0, self.limit - self.run_bytes())

    def snapshot(self) -> dict:
        """``{"limit", "caches": {name: bytes}, "runs", "runs_count"}``: what is held now."""
        with self._lock:
            caches: dict[str, int] = {}
            for c in list(self._caches):
                caches[c.name] = caches.get(c.name, 0) + int(c.nbytes)
            return {"limit": self.limit, "caches": caches, "runs": self.run_bytes(),
                    "runs_count": len(self._held)}

    # -- room -----------------------------------------------------------------------------
    def make_room(self, nbytes: int) -> bool:
        """Evict cache entries (least recently used first, over every cache) until ``nbytes``
        more fit under the limit; False if they cannot (runs hold the rest). Always True
        without a limit."""
        with self._lock:
            return self._make_room(int(nbytes))

    def _make_room(self, nbytes: int) -> bool:
        if self.limit is None:
            return True
        room = self.limit - self.run_bytes() - nbytes
        if room < 0:
            return False
        used = self.cache_bytes()
        while used > room:
            oldest = None
            for c in list(self._caches):
                t = c.oldest_use()
                if t is not None and (oldest is None or t < oldest[0]):
                    oldest = (t, c)
            if oldest is None:
                break
            freed = oldest[1].evict_oldest()
            if freed <= 0 and oldest[1].oldest_use() is not None:
                break  # pragma: no cover (a cache that cannot evict)
            used = self.cache_bytes()
        return used <= room

    def reserve(self, nbytes: int, what: str = "run", check: bool = True) -> Reservation:
        """Reserve ``nbytes`` for a run about to start (caches are evicted to make room).

        Raises :class:`BudgetExceeded` (a ``MemoryError``) with the bytes free for runs when
        they do not fit (after one garbage collection, at most every :data:`COLLECT_INTERVAL`
        s, for results no longer reachable). Without a limit, or with ``check=False`` (bytes
        that are already in memory, e.g. a result that shares another's arrays), nothing is
        refused; the bytes are counted either way.
        Use the result as a context manager: the bytes are released on exit unless
        :meth:`Reservation.hold` tied them to the run's result.
        """
        nbytes = max(0, int(nbytes))
        for attempt in (0, 1):
            with self._lock:
                free = None if self.limit is None or not check else self.limit - self.run_bytes()
                if free is None or nbytes <= free:
                    rid = next(self._ids)
                    self._held[rid] = (what, nbytes)
                    self._make_room(0)
                    return Reservation(self, rid, nbytes)
                retry = attempt == 0 and time.monotonic() - self._collected > COLLECT_INTERVAL
                if retry:
                    self._collected = time.monotonic()
            if not retry:
                break
            gc.collect()  # runs whose owners are unreachable but not yet collected give theirs back
        raise BudgetExceeded(nbytes, max(0, free or 0))  # free is set: a limit refused it

    def _release(self, rid: int) -> None:
        with self._lock:
            self._held.pop(rid, None)


class Reservation:
    """Bytes reserved in a :class:`MemoryBudget` (see :meth:`MemoryBudget.reserve`)."""

    def __init__(self, budget: MemoryBudget, rid: int, nbytes: int) -> None:
        self.budget, self.nbytes = budget, nbytes
        self._rid = rid
        self._held = False

    def hold(self, owner: Any) -> None:
        """Keep the bytes reserved for as long as ``owner`` is alive (a weak reference)."""
        self._held = True
        weakref.finalize(owner, self.budget._release, self._rid)

    def release(self) -> None:
        """Give the bytes back now (unless :meth:`hold` tied them to an owner)."""
        if not self._held:
            self.budget._release(self._rid)

    def __enter__(self) -> Reservation:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


#: The budget of this process.
MEMORY = MemoryBudget()


class ByteLRU:
    """A thread-safe least-recently-used cache bounded by bytes and entries, registered as
    ``name`` in ``budget`` (:data:`MEMORY`).

    ``get``/``put`` by key. Without a limit on the budget, an entry larger than half of
    ``max_bytes`` is not kept, and the oldest entries go once there are more than
    ``max_entries`` or ``max_bytes`` in all. With a limit, ``max_bytes`` does not apply: an
    entry up to :data:`ENTRY_FRACTION` of the limit is kept if the budget makes room for it
    (evicting the least recently used entries of every cache).
    """

    def __init__(self, max_bytes: int, max_entries: int, name: str = "cache",
                 budget: MemoryBudget | None = None) -> None:
        self.max_bytes = int(max_bytes)
        self.max_entries = int(max_entries)
        self.name = name
        self.budget = MEMORY if budget is None else budget
        self._items: OrderedDict[Any, tuple[Any, int, float]] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()
        self.budget.register(self)

    @property
    def nbytes(self) -> int:
        """Bytes held (as given to :meth:`put`)."""
        return self._bytes

    def fits(self, nbytes: int) -> bool:
        """Whether an entry of ``nbytes`` may be kept at all (:meth:`MemoryBudget.entry_limit`;
        with a limit it is kept if the budget also has room for it then)."""
        return int(nbytes) <= self.budget.entry_limit(self.max_bytes)

    def get(self, key) -> Any:
        """The value of ``key`` (now the most recent), or ``None``."""
        with self._lock:
            hit = self._items.get(key)
            if hit is None:
                return None
            self._items[key] = (hit[0], hit[1], time.monotonic())
            self._items.move_to_end(key)
            return hit[0]

    def put(self, key, value, nbytes: int) -> None:
        """Keep ``value`` (of ``nbytes``) under ``key`` if it fits."""
        nbytes = int(nbytes)
        budget = self.budget
        if not self.fits(nbytes):
            return
        with budget._lock:
            with self._lock:
                self._drop(key)
            if budget.limit is not None and not budget._make_room(nbytes):
                return
            with self._lock:
                self._items[key] = (value, nbytes, time.monotonic())
                self._bytes += nbytes
                own_max = self.max_bytes if budget.limit is None else None
                while len(self._items) > self.max_entries or (own_max is not None and self._bytes > own_max):
                    self._pop_oldest()

    def _drop(self, key) -> None:
        old = self._items.pop(key, None)
        if old is not None:
            self._bytes -= old[1]

    def _pop_oldest(self) -> int:
        _, (_, n, _) = self._items.popitem(last=False)
        self._bytes -= n
        return n

    def oldest_use(self) -> float | None:
        """When the least recently used entry was last used (``time.monotonic``), or ``None``."""
        with self._lock:
            if not self._items:
                return None
            return next(iter(self._items.values()))[2]

    def evict_oldest(self) -> int:
        """Forget the least recently used entry; its bytes (0 when empty)."""
        with self._lock:
            return self._pop_oldest() if self._items else 0

    def clear(self) -> None:
        """Forget everything."""
        with self._lock:
            self._items.clear()
            self._bytes = 0

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)


class _SizedFunctionCache:
    """A ``functools.lru_cache`` as the budget sees it: ``entry_bytes`` an entry, evicted whole
    (it cannot evict one entry; it is evicted last, after every :class:`ByteLRU` entry)."""

    def __init__(self, name: str, func, entry_bytes: int, budget: MemoryBudget) -> None:
        self.name, self._func, self.entry_bytes = name, func, int(entry_bytes)
        budget.register(self)

    @property
    def nbytes(self) -> int:
        return self._func.cache_info().currsize * self.entry_bytes

    def oldest_use(self) -> float | None:
        # after every ByteLRU entry: a small cache of cheap results, cleared as a whole
        return float("inf") if self._func.cache_info().currsize else None

    def evict_oldest(self) -> int:
        n = self.nbytes
        self._func.cache_clear()
        return n


def sized_lru_cache(name: str, maxsize: int, entry_bytes: int, budget: MemoryBudget | None = None):
    """``functools.lru_cache(maxsize)`` registered in ``budget`` (:data:`MEMORY`) as ``name``,
    each entry counted as ``entry_bytes`` (an upper bound): for small caches of cheap results
    (models, curves), which the budget clears as a whole when nothing else is left to evict.
    The function keeps ``cache_info`` and ``cache_clear``."""

    def decorate(func):
        cached = functools.lru_cache(maxsize=maxsize)(func)
        owner = MEMORY if budget is None else budget
        cached._budget_entry = _SizedFunctionCache(name, cached, entry_bytes, owner)
        return cached

    return decorate


def nbytes_of(obj, _depth: int = 0) -> int:
    """The bytes of the numpy arrays (and bytes objects) in ``obj``, looking into tuples, lists,
    dicts and the attributes of plain objects and dataclasses (a few levels deep): a cache
    entry's size, for :meth:`ByteLRU.put`."""
    nb = getattr(obj, "nbytes", None)
    if isinstance(nb, int) and hasattr(obj, "dtype"):
        return nb
    if isinstance(obj, (bytes, bytearray, memoryview)):
        return len(obj)
    if _depth > 4 or isinstance(obj, (str, int, float, complex, bool, type(None))):
        return 0
    items: Iterable[Any]
    if isinstance(obj, dict):
        items = obj.values()
    elif isinstance(obj, (tuple, list, set, frozenset)):
        items = obj
    elif hasattr(obj, "__dict__"):
        items = vars(obj).values()
    elif hasattr(obj, "__slots__"):
        items = [getattr(obj, s, None) for s in obj.__slots__]
    else:
        return 0
    return sum(nbytes_of(v, _depth + 1) for v in items)


_UNITS = {"": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}
_AMOUNT = re.compile(r"\s*([0-9]*\.?[0-9]+(?:e[+-]?[0-9]+)?)\s*([kmgt]?)(?:i?b)?\s*", re.IGNORECASE)


def parse_bytes(text: str | int | float) -> int:
    """Bytes from ``text``: a number of bytes (``1500000000``, ``1.5e9``) or a number with a
    binary suffix, case-insensitive: ``K``, ``M``, ``G``, ``T``, optionally followed by ``B`` or
    ``iB`` (``512M``, ``1.5G``, ``2GiB``, ``800MB``: powers of 1024). Raises ``ValueError``
    naming the text for anything else."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        value = float(text)
    else:
        m = _AMOUNT.fullmatch(str(text))
        if m is None:
            raise ValueError(f"{text!r} is not an amount of memory: give bytes, or a number with K, M, G "
                             "or T (e.g. 1.5G)")
        value = float(m.group(1)) * _UNITS[m.group(2).lower()]
    if not 0 <= value < 2**63:
        raise ValueError(f"{text!r} is not an amount of memory: give a positive number (e.g. 1.5G)")
    return int(value)
