"""Track sets -> the online scorer: the one path the scorer service and replay both take.

Per track set: its past rows go to the scorer (once per track, even in a skipped set); sets
closer than ``1 / update_hz`` after the last scored one are skipped (a set older than it, a
restart, is scored); only confirmed tracks observed within TRACK_FRESH_S (schemas/tracks.py) are scored; the
robot's track is the one nearest a fresh robot pose (within ROBOT_MATCH_M), kept while that
track lives.
"""

from __future__ import annotations

import math

import numpy as np

from darkpath.schemas.models import TrackSet
from darkpath.scorer.online import AlertEvent, OnlineScorer

__all__ = ["ROBOT_MATCH_M", "TrackFeed", "match_robot"]

ROBOT_MATCH_M = 1.0


def match_robot(ids: np.ndarray, mean: np.ndarray, robot_xy: np.ndarray | None,
                previous: int | None) -> int | None:
    """The robot's track: the one nearest a fresh robot pose (within ROBOT_MATCH_M); without
    a fresh pose, the previously matched track while it lives."""
    if robot_xy is not None and len(mean):
        d = np.linalg.norm(mean - robot_xy, axis=1)
        i = int(np.argmin(d))
        if d[i] <= ROBOT_MATCH_M:
            return int(ids[i])
    return previous if previous is not None and previous in ids else None


class TrackFeed:
    def __init__(self, scorer: OnlineScorer, update_hz: float) -> None:
        self.scorer = scorer
        self.period = 1.0 / update_hz
        self.t = -math.inf
        self.robot_track: int | None = None
        self.skipped = 0

    def push(self, ts: TrackSet, robot_xy: np.ndarray | None = None) -> list[AlertEvent] | None:
        """Score one track set (None when skipped by the rate limit); robot_xy: a fresh robot
        pose, or None."""
        if len(ts.past):
            self.scorer.add_past(ts.past)
        if self.t <= ts.t < self.t + self.period - 1e-9:
            self.skipped += 1
            return None
        ts = ts.select(ts.observed())
        self.t = ts.t
        self.robot_track = match_robot(ts.ids, ts.mean, robot_xy, self.robot_track)
        roles = ["robot" if tid == self.robot_track else "unknown" for tid in ts.ids.tolist()]
        return self.scorer.update(ts.t, ts.ids, ts.mean, ts.velocity, roles, ts.friendly)
