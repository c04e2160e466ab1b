"""The rows of tracks.csv (`darkpath replay` and `darkpath record`): one per track per camera
frame time, not one per fusion cycle.

A track gets a row when a camera frame updated it (its ``last_update`` moved on), stamped with
that frame's capture time; the cycles in between, which only predict, add nothing.
"""

from __future__ import annotations

import numpy as np

HEADER = ["t", "track_id", "x", "y", "role"]


class FrameRows:
    """Remembers each track's last written frame time."""

    def __init__(self) -> None:
        self.written: dict[int, float] = {}

    def past(self, past: np.ndarray) -> list[tuple[float, int, float, float]]:
        """(t, track_id, x, y) of a track set's past rows (TrackSet.past), each written once:
        a track's frame rows then start after its last past sample."""
        out = []
        for t, tid_f, x, y in past.tolist():
            tid = int(tid_f)
            self.written[tid] = max(self.written.get(tid, -np.inf), t)
            out.append((t, tid, x, y))
        return out

    def rows(self, ids: np.ndarray, mean: np.ndarray, last_update: np.ndarray,
             mask: np.ndarray) -> list[tuple[float, int, float, float]]:
        """(t, track_id, x, y) of the tracks in ``mask`` updated by a frame since their last row."""
        out = []
        for i in np.flatnonzero(mask):
            tid, t = int(ids[i]), float(last_update[i])
            if t > self.written.get(tid, -np.inf):
                self.written[tid] = t
                out.append((t, tid, float(mean[i, 0]), float(mean[i, 1])))
        return out
