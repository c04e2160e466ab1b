"""Watching a running site from any Zenoh client: one live line per second, alerts, goals.

Used by the demo and the end-to-end tests; ``darkpath record`` is its CSV-only cousin.
"""

from __future__ import annotations

import csv
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING

import zenoh

from darkpath.schemas import keys
from darkpath.schemas.codec import DecodeError, decode
from darkpath.schemas.config import SiteConfig
from darkpath.schemas.models import Alert, InterceptTarget, ScoreSet, TrackSet
from darkpath.schemas.tracks import TRACK_CONFIRMED, TRACK_FRESH_S
from darkpath.trackscsv import HEADER, FrameRows

if TYPE_CHECKING:
    import _csv  # the type of a csv.writer (typeshed's name)


@dataclass
class SiteMonitor:
    """Subscribes to a site's tracks, scores, alerts, intercepts and the robot goal key."""

    site: SiteConfig
    tracks_csv: Path | None = None
    tracks: TrackSet | None = None
    scores: ScoreSet | None = None
    alerts: list[Alert] = field(default_factory=list)
    intercepts: list[InterceptTarget] = field(default_factory=list)
    goals: list[tuple[float, bytes]] = field(default_factory=list)
    invalid: int = 0
    track_sets: int = 0
    rows: int = 0
    _frame_rows: FrameRows = field(default_factory=FrameRows)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _subs: list[zenoh.Subscriber] = field(default_factory=list)
    _fh: IO[str] | None = None
    _writer: _csv.Writer | None = None

    def start(self, session: zenoh.Session) -> SiteMonitor:
        s = self.site.site
        if self.tracks_csv is not None:
            self.tracks_csv.parent.mkdir(parents=True, exist_ok=True)
            self._fh = self.tracks_csv.open("w", newline="")
            self._writer = csv.writer(self._fh)
            self._writer.writerow(HEADER)
        r = self.site.robot
        goal_key = keys.ros2dds_topic(r.namespace, r.goal_topic)
        self._subs = [
            session.declare_subscriber(keys.tracks(s), self._on(TrackSet, self._tracks)),
            session.declare_subscriber(keys.scores(s), self._on(ScoreSet, self._scores)),
            session.declare_subscriber(keys.alerts(s), self._on(Alert, self._alert)),
            session.declare_subscriber(keys.intercept(s), self._on(InterceptTarget, self._intercept)),
            session.declare_subscriber(goal_key, self._goal),
        ]
        return self

    def stop(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._subs = []
        with self._lock:
            if self._fh is not None:
                self._fh.close()
                self._fh = None

    def _on(self, cls, handler):
        def callback(sample: zenoh.Sample) -> None:
            try:
                msg = decode(sample.payload.to_bytes(), cls)
            except DecodeError:
                self.invalid += 1
                return
            with self._lock:
                handler(msg)

        return callback

    def _tracks(self, ts: TrackSet) -> None:
        self.tracks = ts
        self.track_sets += 1
        if self._writer is None:
            return
        roles = self.roles()
        # the past of tracks reported for the first time: earlier than their rows below
        for t, tid, x, y in self._frame_rows.past(ts.past):
            self._writer.writerow([f"{t:.3f}", tid, f"{x:.3f}", f"{y:.3f}", roles.get(tid, "unknown")])
            self.rows += 1
        seen = (ts.status == TRACK_CONFIRMED) & (ts.t - ts.last_update <= TRACK_FRESH_S)
        for t, tid, x, y in self._frame_rows.rows(ts.ids, ts.mean, ts.last_update, seen):
            self._writer.writerow([f"{t:.3f}", tid, f"{x:.3f}", f"{y:.3f}", roles.get(tid, "unknown")])
            self.rows += 1

    def _scores(self, sc: ScoreSet) -> None:
        self.scores = sc

    def _alert(self, a: Alert) -> None:
        self.alerts.append(a)

    def _intercept(self, it: InterceptTarget) -> None:
        self.intercepts.append(it)

    def _goal(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.goals.append((time.time(), sample.payload.to_bytes()))

    def roles(self) -> dict[int, str]:
        if self.scores is None:
            return {}
        return {s.track_id: s.role for s in self.scores.scores}

    def line(self) -> str:
        """One human line: time, tracks with roles and covert scores, alerts so far."""
        with self._lock:
            ts, sc, alerts = self.tracks, self.scores, list(self.alerts)
        if ts is None:
            return "waiting for tracks..."
        by_id = {s.track_id: s for s in sc.scores} if sc is not None else {}
        parts = []
        for i in range(len(ts)):
            if ts.status[i] != TRACK_CONFIRMED:
                continue
            tid = int(ts.ids[i])
            s = by_id.get(tid)
            role = s.role if s else "?"
            score = f"{s.covert_score:.2f}" if s and s.covert_score is not None else "-"
            parts.append(f"#{tid} {role} ({ts.mean[i, 0]:.1f},{ts.mean[i, 1]:.1f}) covert={score}")
        raised = {a.track_id for a in alerts if a.state == "raised"}
        return (f"t={ts.t:7.1f}  {len(parts)} tracks: " + "; ".join(parts)
                + (f"  ALERTS: {sorted(raised)}" if raised else ""))
