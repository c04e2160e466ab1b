"""Operator role overrides: bounded, kept only while their person is tracked, kept across restarts.

Track ids are unique within a site's run (fusion reserves them across restarts, fusion/ids.py),
so an override keyed by id cannot land on another person by id reuse. When its track is lost
(a fusion restart renumbers everyone) the override follows the person: it moves to a newer
track born after the loss, within REATTACH_S and REATTACH_M of where the old one was last
seen, the nearest if several. An override for a track the scorer does not know is refused;
one whose track has been gone for ``ttl_s`` without a successor expires. An assignment stamped
more than ROLE_MAX_AGE_S before the scorer's clock (a replayed message) or ahead of it by more
than the site's clock skew is refused by the service. The overrides are
saved to a small JSON file on every change, so a scorer restart keeps them.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

MAX_OVERRIDES = 256
LOST_S = 1.0  # a track unseen this long is lost: its override may move to a successor
REATTACH_S = 5.0
REATTACH_M = 1.5
ROLE_MAX_AGE_S = 30.0  # the console stamps a role with the track set it was chosen on

# track id -> (first seen, last seen, (2,) position), as the scorer knows its tracks
Tracks = dict[int, tuple[float, float, np.ndarray]]


@dataclass
class RoleOverrides:
    ttl_s: float
    path: Path | None = None
    max_overrides: int = MAX_OVERRIDES
    roles: dict[int, str] = field(default_factory=dict)
    last_seen: dict[int, float] = field(default_factory=dict)
    refused: int = 0
    expired: int = 0
    save_failures: int = 0

    def __post_init__(self) -> None:
        if self.path is not None:
            with contextlib.suppress(OSError, ValueError, TypeError, AttributeError):
                saved = json.loads(self.path.read_text())
                self.roles = {int(k): str(v) for k, v in saved.items()}

    def assign(self, track_id: int, role: str | None, known: bool, t: float) -> bool:
        """Set (or clear, role None) an override; refused for an unknown track or when full."""
        if role is None:
            if self.roles.pop(track_id, None) is not None:
                self.last_seen.pop(track_id, None)
                self._save()
            return True
        if not known or (track_id not in self.roles and len(self.roles) >= self.max_overrides):
            self.refused += 1
            return False
        self.roles[track_id] = role
        self.last_seen[track_id] = t
        self._save()
        return True

    def follow(self, tracks: Tracks, t: float) -> list[tuple[int, int]]:
        """Move the overrides of lost tracks to their successors; returns (old, new) ids."""
        moves = []
        for tid in list(self.roles):
            if tid not in tracks or t - tracks[tid][1] <= LOST_S:
                continue
            lost_at, where = tracks[tid][1], tracks[tid][2]
            best, best_d = None, REATTACH_M
            for j, (first, _last, xy) in tracks.items():
                if j <= tid or j in self.roles or not lost_at - 0.5 <= first <= lost_at + REATTACH_S:
                    continue
                d = float(np.hypot(*(np.asarray(xy) - where)))
                if d <= best_d:
                    best, best_d = j, d
            if best is not None:
                self.roles[best] = self.roles.pop(tid)
                self.last_seen.pop(tid, None)
                self.last_seen[best] = t
                moves.append((tid, best))
        if moves:
            self._save()
        return moves

    def expire(self, live: set[int], t: float) -> list[int]:
        """Forget overrides whose track has not been live for ``ttl_s``; returns their ids."""
        gone = []
        for tid in list(self.roles):
            if tid in live or tid not in self.last_seen:
                self.last_seen[tid] = t
            elif t - self.last_seen[tid] > self.ttl_s:
                gone.append(tid)
        for tid in gone:
            del self.roles[tid]
            del self.last_seen[tid]
        self.expired += len(gone)
        if gone:
            self._save()
        return gone

    def _save(self) -> None:
        if self.path is None:
            return
        try:  # an unwritable folder costs the restart, never the override
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_suffix(".tmp")
            tmp.write_text(json.dumps({str(k): v for k, v in self.roles.items()}))
            os.replace(tmp, self.path)
        except OSError:
            self.save_failures += 1
