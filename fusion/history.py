"""Bounded per-track history: one (capacity, H) ring per field, so memory is fixed."""

from __future__ import annotations

import numpy as np


class HistoryRing:
    """The last ``length`` (t, x, y, spread) samples of every filter slot."""

    def __init__(self, length: int, capacity: int) -> None:
        self.length = int(length)
        self.data = np.zeros((capacity, self.length, 4), dtype=np.float64)
        self.head = np.zeros(capacity, dtype=np.int64)
        self.count = np.zeros(capacity, dtype=np.int64)

    def grow(self, capacity: int) -> None:
        extra = capacity - self.head.shape[0]
        if extra > 0:
            self.data = np.concatenate([self.data, np.zeros((extra, self.length, 4))])
            self.head = np.concatenate([self.head, np.zeros(extra, dtype=np.int64)])
            self.count = np.concatenate([self.count, np.zeros(extra, dtype=np.int64)])

    def reset(self, slots: np.ndarray) -> None:
        self.head[slots] = 0
        self.count[slots] = 0

    def push(self, slots: np.ndarray, t: np.ndarray, xy: np.ndarray, spread: np.ndarray) -> None:
        """Append one sample per slot (vectorised over slots)."""
        slots = np.asarray(slots, dtype=np.int64)
        pos = self.head[slots]
        self.data[slots, pos, 0] = t
        self.data[slots, pos, 1:3] = xy
        self.data[slots, pos, 3] = spread
        self.head[slots] = (pos + 1) % self.length
        self.count[slots] = np.minimum(self.count[slots] + 1, self.length)

    def get(self, slot: int, n: int | None = None) -> np.ndarray:
        """The last ``n`` samples of one slot, oldest first: (n, 4) t, x, y, spread."""
        have = int(self.count[slot])
        n = have if n is None else max(0, min(int(n), have))
        idx = (self.head[slot] - n + np.arange(n)) % self.length
        return self.data[slot, idx].copy()

    def extend(self, slots: np.ndarray, t: np.ndarray, xy: np.ndarray, spread: float,
               n: np.ndarray) -> None:
        """Append the first ``n[i]`` of the samples ``t[i], xy[i]`` ((k, L), (k, L, 2), oldest
        first) to slot ``slots[i]``, all with one spread; only the newest ``length`` fit."""
        slots = np.asarray(slots, dtype=np.int64)
        n = np.minimum(np.asarray(n, dtype=np.int64), t.shape[1] if t.ndim == 2 else 0)
        j = np.arange(t.shape[1] if t.ndim == 2 else 0)
        take = (j[None, :] < n[:, None]) & (j[None, :] >= n[:, None] - self.length)
        row, col = np.nonzero(take)
        if row.shape[0] == 0:
            return
        s = slots[row]
        first = np.maximum(n - self.length, 0)
        pos = (self.head[s] + col - first[row]) % self.length
        self.data[s, pos, 0] = t[row, col]
        self.data[s, pos, 1:3] = xy[row, col]
        self.data[s, pos, 3] = spread
        added = np.minimum(n, self.length)
        self.head[slots] = (self.head[slots] + added) % self.length
        self.count[slots] = np.minimum(self.count[slots] + added, self.length)
