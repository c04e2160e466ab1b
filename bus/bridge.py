"""Zenoh callback thread -> asyncio, waking the loop once per burst.

Zenoh runs callbacks on its own thread; they must never block. :class:`Bridge` appends each
item to a bounded buffer and schedules a single loop wake-up for however many items arrive
before the loop gets to them. When the buffer is full the item is dropped and counted.
"""

from __future__ import annotations

import asyncio
import threading
from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")


class Bridge(Generic[T]):
    def __init__(self, loop: asyncio.AbstractEventLoop, maxlen: int = 4096) -> None:
        self._loop = loop
        self._buf: deque[T] = deque()
        self._maxlen = maxlen
        self._lock = threading.Lock()
        self._wake_pending = False
        self._event = asyncio.Event()
        self.received = 0
        self.dropped = 0
        self.wakes = 0
        self.wake_requests = 0
        self.closed = False

    def __call__(self, item: T) -> None:
        """Zenoh-thread side; O(1), never blocks on the loop."""
        with self._lock:
            if len(self._buf) >= self._maxlen:
                self.dropped += 1
                return
            self._buf.append(item)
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

    def drain(self) -> list[T]:
        with self._lock:
            items = list(self._buf)
            self._buf.clear()
            self._wake_pending = False
        self._event.clear()
        return items

    async def get_batch(self, timeout: float | None = None) -> list[T]:
        """Everything buffered, waiting up to ``timeout`` for at least one item."""
        items = self.drain()
        if items:
            return items
        try:
            await asyncio.wait_for(self._event.wait(), timeout)
        except TimeoutError:
            return []
        return self.drain()

    def __len__(self) -> int:
        return len(self._buf)
