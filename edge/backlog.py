"""What an edge keeps while nothing can receive its batches (router down, link cut, core not
up yet): encoded batches in arrival order, bounded by bytes and by age; the oldest go first."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field


@dataclass
class Backlog:
    """``max_bytes`` of payloads at most, none older than ``max_age_s`` (times in seconds of one
    monotonic clock). ``dropped_full`` / ``dropped_old`` count what was let go and why."""

    max_bytes: int
    max_age_s: float
    nbytes: int = 0
    dropped_full: int = 0
    dropped_old: int = 0
    _items: deque[tuple[float, bytes]] = field(default_factory=deque)

    def __len__(self) -> int:
        return len(self._items)

    def add(self, payload: bytes, now: float) -> None:
        """Hold ``payload``; the oldest make room when the bytes would exceed the bound."""
        self.expire(now)
        if len(payload) > self.max_bytes:
            self.dropped_full += 1
            return
        self._items.append((now, payload))
        self.nbytes += len(payload)
        while self.nbytes > self.max_bytes:
            self._pop()
            self.dropped_full += 1

    def expire(self, now: float) -> None:
        """Let go of the payloads held longer than ``max_age_s``."""
        while self._items and now - self._items[0][0] > self.max_age_s:
            self._pop()
            self.dropped_old += 1

    def take(self, now: float) -> list[bytes]:
        """Everything still young enough, oldest first; the backlog is left empty."""
        self.expire(now)
        out = [p for _, p in self._items]
        self._items.clear()
        self.nbytes = 0
        return out

    def _pop(self) -> None:
        _, payload = self._items.popleft()
        self.nbytes -= len(payload)
