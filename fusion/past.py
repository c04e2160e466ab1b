"""A track's past: the samples from before it was reported, handed on once.

An online tracker reports a track only once its initiation cluster persisted and it is
confirmed, so the first fraction of a second of every person is missing from its reported rows.
The measurements that formed the cluster (and, for a track confirmed later, its tentative
samples) are that past. The ledger keeps, per filter slot, when the track was first seen
confirmed and whether its past was handed on; ``collect`` returns the past of the tracks
reported for the first time: their history samples strictly before the state time of the first
table in which they are confirmed (so before any row a recorder writes of them, whatever its
coasting rule), each sample exactly once over the run.
"""

from __future__ import annotations

import numpy as np

from darkpath.fusion.history import HistoryRing

NO_PAST = np.zeros((0, 4))


class PastLedger:
    """Per slot: time first seen confirmed (NaN: not yet) and whether its past was told."""

    def __init__(self, capacity: int) -> None:
        self.confirmed_t = np.full(capacity, np.nan)
        self.told = np.zeros(capacity, dtype=bool)

    def grow(self, capacity: int) -> None:
        extra = capacity - self.told.shape[0]
        if extra > 0:
            self.confirmed_t = np.concatenate([self.confirmed_t, np.full(extra, np.nan)])
            self.told = np.concatenate([self.told, np.zeros(extra, dtype=bool)])

    def reset(self, slots: np.ndarray) -> None:
        self.confirmed_t[slots] = np.nan
        self.told[slots] = False

    def collect(
        self,
        hist: HistoryRing,
        slots: np.ndarray,
        ids: np.ndarray,
        t: np.ndarray,
        confirmed: np.ndarray,
        reported: np.ndarray,
    ) -> np.ndarray:
        """(n, 4) t, track_id, x, y: the past of ``slots`` reported now for the first time
        (``reported``), oldest first per track, tracks in the order given. ``t`` is each
        slot's state time (its row's in this table), ``confirmed`` its status."""
        first = confirmed & np.isnan(self.confirmed_t[slots])
        self.confirmed_t[slots[first]] = t[first]
        due = np.flatnonzero(reported & ~self.told[slots])
        if due.shape[0] == 0:
            return NO_PAST
        self.told[slots[due]] = True
        parts = []
        for i in due.tolist():
            h = hist.get(int(slots[i]))
            h = h[h[:, 0] < self.confirmed_t[slots[i]] - 1e-9]
            if h.shape[0]:
                parts.append(np.column_stack([h[:, 0], np.full(h.shape[0], float(ids[i])),
                                              h[:, 1:3]]))
        return np.concatenate(parts) if parts else NO_PAST
