"""The console's view model: what the page shows, built from the site's messages (pure).

:class:`SiteView` takes decoded messages (TrackSet, ScoreSet, Alert, InterceptTarget, RobotPose,
ServiceStatus, liveliness) and answers plain JSON-able dicts: ``frame()`` for the per-update
push, ``snapshot()`` for a page that just connected (with every track's past).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from darkpath.schemas.models import (
    TRACK_CONFIRMED,
    Alert,
    InterceptTarget,
    RobotPose,
    ScoreSet,
    ServiceStatus,
    TrackSet,
)
from darkpath.snapshot import TrackView

TRAIL_POINTS = 1200  # per track, sent once on connect; the page extends them from each frame
TRAIL_STEP_M = 0.1  # a trail point is kept when the track moved this far (or TRAIL_STEP_S passed)
TRAIL_STEP_S = 1.0
MAX_ALERTS = 200
MAX_NOTICES = 50
SERVICE_STALE_S = 5.0  # no status for this long: the page says the service is silent


def _num(v: float | None, nd: int = 3) -> float | None:
    if v is None or not np.isfinite(v):
        return None
    return round(float(v), nd)


@dataclass
class ServiceState:
    service: str
    instance: str
    alive: bool = False
    status: ServiceStatus | None = None
    last_status_wall: float = 0.0
    starts: int = 0
    last_uptime: float = 0.0

    def row(self, now: float) -> dict[str, Any]:
        st = self.status
        silent = st is None or now - self.last_status_wall > SERVICE_STALE_S
        return {"service": self.service, "id": self.instance, "alive": self.alive,
                "state": "silent" if silent and self.alive else (st.state if st else "unknown"),
                "uptime_s": _num(st.uptime_s, 1) if st else None, "restarts": max(self.starts - 1, 0)}


@dataclass
class SiteView:
    """Everything the page shows, updated message by message."""

    site: str
    tracks: TrackSet | None = None
    scores: dict[int, dict[str, Any]] = field(default_factory=dict)
    trails: dict[int, deque[tuple[float, float, float]]] = field(default_factory=dict)
    alerts: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=MAX_ALERTS))
    notices: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=MAX_NOTICES))
    robot: RobotPose | None = None
    goal: InterceptTarget | None = None
    services: dict[tuple[str, str], ServiceState] = field(default_factory=dict)
    epoch: int | None = None

    # -- inputs ---------------------------------------------------------------------------
    def on_tracks(self, ts: TrackSet) -> None:
        if self.epoch is not None and ts.epoch != self.epoch:
            self.notice("fusion", f"fusion restarted (session {ts.epoch}): track ids start again")
            self.trails.clear()
        self.epoch = ts.epoch
        for t, tid_f, x, y in ts.past.tolist():
            self._trail(int(tid_f)).append((round(t, 2), round(x, 3), round(y, 3)))
        for i in np.flatnonzero(ts.status == TRACK_CONFIRMED):
            trail = self._trail(int(ts.ids[i]))
            x, y = float(ts.mean[i, 0]), float(ts.mean[i, 1])
            last = trail[-1] if trail else None
            if last is None or (ts.t > last[0] and (ts.t - last[0] >= TRAIL_STEP_S
                                                    or np.hypot(x - last[1], y - last[2]) >= TRAIL_STEP_M)):
                trail.append((round(ts.t, 2), round(x, 3), round(y, 3)))
        live = set(ts.ids.tolist())
        for tid in [k for k in self.trails if k not in live]:
            del self.trails[tid]
        self.tracks = ts

    def _trail(self, tid: int) -> deque[tuple[float, float, float]]:
        if tid not in self.trails:
            self.trails[tid] = deque(maxlen=TRAIL_POINTS)
        return self.trails[tid]

    def on_scores(self, sc: ScoreSet) -> None:
        self.scores = {s.track_id: {"role": s.role, "score": _num(s.covert_score), "verdict": s.verdict,
                                    "metrics": {k: _num(v) for k, v in s.metrics.items()}}
                       for s in sc.scores}

    def on_alert(self, a: Alert) -> dict[str, Any]:
        row = {"t": _num(a.t, 2), "track_id": a.track_id, "state": a.state,
               "score": _num(a.covert_score), "position": [_num(a.position[0]), _num(a.position[1])],
               "evidence": {k: _num(v) for k, v in a.evidence.items()},
               "trail": [list(p) for p in self.trails.get(a.track_id, ())]}
        self.alerts.appendleft(row)
        return row

    def on_intercept(self, it: InterceptTarget) -> None:
        self.goal = it

    def on_robot(self, pose: RobotPose) -> None:
        self.robot = pose

    def on_status(self, st: ServiceStatus, now: float | None = None) -> None:
        s = self._service(st.service, st.instance)
        if s.status is not None and st.uptime_s + 1e-3 < s.last_uptime:
            s.starts += 1
            self.notice(st.service, f"{st.service}/{st.instance} restarted")
        elif s.status is None and s.starts == 0:
            s.starts = 1
        s.status, s.last_uptime = st, st.uptime_s
        s.last_status_wall = time.time() if now is None else now

    def on_alive(self, service: str, instance: str, alive: bool) -> None:
        s = self._service(service, instance)
        if alive and not s.alive:
            s.starts += 1
            if s.starts > 1:
                self.notice(service, f"{service}/{instance} is back")
        elif not alive and s.alive:
            self.notice(service, f"{service}/{instance} went away")
            s.status = None  # its last status no longer says anything
        s.alive = alive

    def _service(self, service: str, instance: str) -> ServiceState:
        key = (service, instance)
        if key not in self.services:
            self.services[key] = ServiceState(service, instance)
        return self.services[key]

    def notice(self, source: str, text: str, now: float | None = None) -> dict[str, Any]:
        row = {"wall": round(time.time() if now is None else now, 3), "source": source, "text": text}
        self.notices.appendleft(row)
        return row

    # -- outputs --------------------------------------------------------------------------
    def has_track(self, track_id: int) -> bool:
        ts = self.tracks
        return ts is not None and bool(np.any(ts.ids == track_id))

    def track_rows(self) -> list[dict[str, Any]]:
        ts = self.tracks
        if ts is None:
            return []
        rows = []
        for i in np.flatnonzero(ts.status == TRACK_CONFIRMED):
            tid = int(ts.ids[i])
            sc = self.scores.get(tid, {})
            c = ts.cov[i]
            rows.append({
                "id": tid, "x": _num(ts.mean[i, 0]), "y": _num(ts.mean[i, 1]),
                "vx": _num(ts.velocity[i, 0]), "vy": _num(ts.velocity[i, 1]),
                "cov": [_num(c[0, 0], 4), _num(c[0, 1], 4), _num(c[1, 1], 4)],
                "coasting": bool(ts.t - ts.last_update[i] > 0.5),
                "role": sc.get("role", "unknown"), "score": sc.get("score"),
                "verdict": sc.get("verdict", "unknown"),
            })
        return rows

    def track_view(self) -> TrackView:
        """The confirmed tracks with their roles and scores, for figure 3 (darkpath/snapshot.py)."""
        ts = self.tracks
        if ts is None:
            return TrackView.empty()
        keep = np.flatnonzero(ts.status == TRACK_CONFIRMED)
        ids = ts.ids[keep]
        return TrackView(ids, ts.mean[keep], ts.cov[keep], ts.velocity[keep],
                         [self.scores.get(int(i), {}).get("role", "unknown") for i in ids],
                         [self.scores.get(int(i), {}).get("score") for i in ids])

    def frame(self, now: float | None = None) -> dict[str, Any]:
        """The per-update message: tracks, robot, goal, services (trails grow on the page)."""
        now = time.time() if now is None else now
        ts = self.tracks
        return {
            "type": "frame", "t": None if ts is None else _num(ts.t, 3),
            "tracks": self.track_rows(),
            "robot": None if self.robot is None else
            {"x": _num(self.robot.x), "y": _num(self.robot.y), "yaw": _num(self.robot.yaw)},
            "goal": None if self.goal is None else
            {"x": _num(self.goal.x), "y": _num(self.goal.y), "track_id": self.goal.track_id},
            "services": [s.row(now) for _, s in sorted(self.services.items())],
        }

    def snapshot(self, now: float | None = None) -> dict[str, Any]:
        """A newly connected page: the frame plus every trail, alert and notice."""
        out = self.frame(now)
        out.update(type="snapshot", trails={str(k): [list(p) for p in v] for k, v in self.trails.items()},
                   alerts=list(self.alerts), notices=list(self.notices),
                   metrics={str(k): v["metrics"] for k, v in self.scores.items()})
        return out
