"""Zenoh callback thread -> asyncio, waking the loop once per burst; bounded and fair.

Zenoh runs callbacks on its own thread; they must never block. :class:`Bridge` appends each
item to a per-key buffer and schedules a single loop wake-up for however many items arrive
before the loop gets to them. Intake is bounded in items and in bytes, and each key (a
camera's blobs key, say) may hold at most its fair share of the bytes — the budget divided
by the keys holding anything — so one flooding key fills only its own share and is dropped
from, never the others. The loop takes items round-robin across keys. Every drop is counted,
per key.
"""

from __future__ import annotations

import asyncio
import threading
from collections import defaultdict, deque
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")
MAX_KEYS_COUNTED = 64  # drops of further keys are counted under OTHER_KEYS
OTHER_KEYS = "<other>"


def _one_key(_item: object) -> str:
    return ""


def _no_size(_item: object) -> int:
    return 0


class Bridge(Generic[T]):
    def __init__(self, loop: asyncio.AbstractEventLoop, maxlen: int = 4096,
                 key: Callable[[T], str] = _one_key, size: Callable[[T], int] = _no_size,
                 max_bytes: int | None = None) -> None:
        self._loop = loop
        self._queues: dict[str, deque[tuple[T, int]]] = {}
        self._bytes: dict[str, int] = defaultdict(int)
        self._n = 0
        self._maxlen = maxlen
        self._key = key
        self._size = size
        self.max_bytes = max_bytes
        self._lock = threading.Lock()
        self._wake_pending = False
        self._event = asyncio.Event()
        self.received = 0
        self.dropped = 0
        self.dropped_by_key: dict[str, int] = defaultdict(int)
        self.wakes = 0
        self.wake_requests = 0
        self.closed = False

    def _drop(self, key: str) -> None:
        self.dropped += 1
        known = key in self.dropped_by_key or len(self.dropped_by_key) < MAX_KEYS_COUNTED
        self.dropped_by_key[key if known else OTHER_KEYS] += 1

    def __call__(self, item: T) -> None:
        """Zenoh-thread side; O(1), never blocks on the loop."""
        key = self._key(item)
        size = self._size(item)
        with self._lock:
            held = self._bytes.get(key, 0)
            if self._n >= self._maxlen:
                self._drop(key)
                return
            if self.max_bytes is not None:
                keys = len(self._queues) + (key not in self._queues)
                if held + size > self.max_bytes // keys and held > 0:
                    self._drop(key)
                    return
            q = self._queues.get(key)
            if q is None:
                q = self._queues[key] = deque()
            q.append((item, size))
            self._bytes[key] = held + size
            self._n += 1
            self.received += 1
            if self._wake_pending:
                return
            self._wake_pending = True
            self.wake_requests += 1
        try:
            self._loop.call_soon_threadsafe(self._wake)
        except RuntimeError:  # loop closed during shutdown
            self.closed = True

    def _wake(self) -> None:
        self.wakes += 1
        self._event.set()

    def drain(self, max_items: int | None = None) -> list[T]:
        """Up to ``max_items`` (all when None), taken round-robin across keys."""
        out: list[T] = []
        with self._lock:
            limit = self._n if max_items is None else min(max_items, self._n)
            while len(out) < limit:
                for key in list(self._queues):
                    q = self._queues[key]
                    item, size = q.popleft()
                    out.append(item)
                    self._bytes[key] -= size
                    if not q:
                        del self._queues[key]
                        del self._bytes[key]
                    if len(out) >= limit:
                        break
            self._n -= len(out)
            if self._n == 0:
                self._wake_pending = False
                self._event.clear()
        return out

    async def get_batch(self, timeout: float | None = None, max_items: int | None = None) -> list[T]:
        """What is buffered (at most ``max_items``), waiting up to ``timeout`` for one item."""
        items = self.drain(max_items)
        if items:
            return items
        try:
            await asyncio.wait_for(self._event.wait(), timeout)
        except TimeoutError:
            return []
        return self.drain(max_items)

    @property
    def buffered_bytes(self) -> int:
        return sum(self._bytes.values())

    def __len__(self) -> int:
        return self._n
