"""The online scorer: running covert metrics per track, verdicts, alerts with hysteresis and
intercept targets. Pure: the service feeds it track-set updates and publishes what it returns.

Roles, in order of precedence: an operator override (:meth:`OnlineScorer.set_role`); a role
given in the update other than ``unknown``; friendly evidence (a number in [0, 1] per track)
at or above ``guard_evidence_threshold`` -> guard; where ``second_entry_is_intruder`` is set,
the paper's rule: the first entity to enter is the guard, the second the intruder. Guards and
the robot are friendlies; everyone else is scored.

Running metrics: the one implementation in scorer.metrics, fed one sample per track per
update (its running sums, the samples of the last lag for speeds and guard headings, and the
decimated path); fed a track sample by sample they equal the offline metrics of that track.
Sentry and gaze metrics count only the time some guard was on site, and stay missing (NaN /
None) when none was. The dark-path conformity is computed on demand (:meth:`conformity`).

A track's past (the samples from before the tracker reported it, :meth:`OnlineScorer.add_past`)
is prepended to its decimated path and moves its start time back; the time-weighted metrics
stay those of its updates (guard positions at those earlier times are not known).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from darkpath.schemas.tracks import TRACK_FRESH_S
from darkpath.scorer.classifier import Calibration
from darkpath.scorer.grid import OccupancyGrid, free_components
from darkpath.scorer.metrics import (
    GuardView,
    MetricParams,
    Sums,
    TrackMetrics,
    _hold_heading,
    append_path,
    clamp_near_map,
    finish,
    free_point,
    guard_view,
    lagged_velocity,
    map_context,
    path_metrics,
    sample_terms,
)

__all__ = ["ROLES", "AlertEvent", "OnlineParams", "OnlineScorer", "TrackState", "alert_message"]

ROLES = ("guard", "intruder", "robot", "unknown")


@dataclass(frozen=True)
class OnlineParams:
    metric: MetricParams = field(default_factory=MetricParams)
    min_duration_s: float = 5.0
    alert_margin: float = 0.05
    guard_evidence_threshold: float = 0.5
    second_entry_is_intruder: bool = False
    intercept_horizon_s: float = 3.0
    track_timeout_s: float = 10.0


@dataclass
class AlertEvent:
    kind: str  # "raised" | "cleared"
    track_id: int
    t: float
    score: float
    metrics: dict
    intercept: tuple[float, float] | None = None
    reason: str = ""
    contributions: dict = field(default_factory=dict)


def alert_message(ev: AlertEvent) -> str:
    """One line: the alert, its score and the three cues that pushed it most."""
    text = f"alert {ev.kind}: track {ev.track_id}, covert score {ev.score:.2f}"
    top = sorted(ev.contributions.items(), key=lambda kv: -abs(kv[1]))[:3]
    if top:
        text += " (" + ", ".join(f"{k} {v:+.2f}" for k, v in top) + ")"
    if ev.reason:
        text += f"; {ev.reason}"
    return text


@dataclass
class TrackState:
    """A track's running state: the metric sums (scorer.metrics), the samples of the last
    lag (for its speed and, for a guard, its heading), its decimated path."""

    track_id: int
    first_t: float
    last_t: float
    xy: np.ndarray
    vel: np.ndarray
    role: str = "unknown"
    heading: float = math.nan
    alerted: bool = False
    score: float = math.nan
    sums: Sums = field(default_factory=Sums)
    hist: deque = field(default_factory=deque)
    path: list = field(default_factory=list)
    route: tuple = (None, math.nan)  # (path end the route exposure was computed for, value)
    current: dict = field(default_factory=dict)
    off_map: int = 0

    @property
    def duration_s(self) -> float:
        return self.last_t - self.first_t

    def metrics(self) -> dict:
        """The running metrics (scorer.metrics, JSON-ready; dark-path conformity on demand)."""
        return dict(self.current)

    def push_history(self, t: float, xy: np.ndarray, keep_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Add a sample; drop those no longer needed to look keep_s back. (t, xy) history."""
        self.hist.append((t, float(xy[0]), float(xy[1])))
        while len(self.hist) >= 2 and self.hist[1][0] <= t - keep_s:
            self.hist.popleft()
        h = np.array(self.hist)
        return h[:, 0], h[:, 1:3]


class OnlineScorer:
    def __init__(
        self,
        grid: OccupancyGrid,
        vhat: np.ndarray | None,
        calibration: Calibration | None = None,
        params: OnlineParams | None = None,
    ) -> None:
        self.grid = grid
        self.calibration = calibration or Calibration.default()
        self.params = params or OnlineParams()
        self.ctx = map_context(grid, vhat, self.params.metric)
        self.vhat = self.ctx.vhat
        self.tracks: dict[int, TrackState] = {}
        self.overrides: dict[int, str] = {}
        self.entry_order: list[int] = []
        self.dropped_outside = 0
        self._labels = free_components(grid)
        self._snap_cache: dict[int, np.ndarray] = {}
        self._pending_past: dict[int, np.ndarray] = {}
        self._restored: set[int] = set()

    # ---- roles ------------------------------------------------------------------------------
    def set_role(self, track_id: int, role: str | None) -> None:
        """Operator override; None removes it."""
        if role is None:
            self.overrides.pop(int(track_id), None)
            return
        if role not in ROLES:
            raise ValueError(f"role must be one of {ROLES}, got {role!r}")
        self.overrides[int(track_id)] = role

    def _role(self, tid: int, given: str, evidence: float) -> str:
        if tid in self.overrides:
            return self.overrides[tid]
        if given != "unknown":
            return given
        if np.isfinite(evidence) and evidence >= self.params.guard_evidence_threshold:
            return "guard"
        if self.params.second_entry_is_intruder and tid in self.entry_order[:2]:
            return "guard" if self.entry_order[0] == tid else "intruder"
        return "unknown"

    def restore_alert(self, track_id: int, restore: bool = True) -> None:
        """An alert raised before a restart: its track is alerted (now, or when it appears),
        so it is not raised again and is cleared the usual way. restore False forgets it."""
        tid = int(track_id)
        st = self.tracks.get(tid)
        if not restore:
            self._restored.discard(tid)
        elif st is not None:
            st.alerted = True
        else:
            self._restored.add(tid)

    # ---- updates ----------------------------------------------------------------------------
    def update(
        self,
        t: float,
        track_ids: Sequence[int] | np.ndarray,
        xy: np.ndarray,
        vel: np.ndarray,
        roles: Sequence[str] | None = None,
        friendly: np.ndarray | None = None,
    ) -> list[AlertEvent]:
        """One track-set update at time t (s): ids (N,), mean positions (N, 2) m, velocities
        (N, 2) m/s, roles (N,) and friendly evidence (N,) optional. Returns alert events."""
        ids = np.asarray(track_ids, dtype=np.int64).reshape(-1)
        n = len(ids)
        xy = np.asarray(xy, dtype=float).reshape(n, 2)
        vel = np.asarray(vel, dtype=float).reshape(n, 2)
        roles = list(roles) if roles is not None else ["unknown"] * n
        friendly = np.full(n, np.nan) if friendly is None else np.asarray(friendly, float)
        if len(roles) != n or friendly.shape != (n,):
            raise ValueError(f"{n} tracks but {len(roles)} roles, {friendly.shape} evidence")
        for r in roles:
            if r not in ROLES:
                raise ValueError(f"role must be one of {ROLES}, got {r!r}")
        ok = np.all(np.isfinite(xy), axis=1) & np.all(np.isfinite(vel), axis=1)
        xy = clamp_near_map(self.grid, np.where(ok[:, None], xy, 0.0))
        ok &= self.grid.in_bounds(self.grid.world_to_cell(xy))
        self.dropped_outside += int((~ok).sum())
        m = self.params.metric
        keep_s = max(m.speed_lag_s, m.heading_smooth_s)

        live = []
        for k in np.flatnonzero(ok):
            tid = int(ids[k])
            st = self.tracks.get(tid)
            if st is None:
                st = TrackState(tid, t, t, xy[k].copy(), vel[k].copy())
                st.alerted = tid in self._restored
                self._restored.discard(tid)
                self.tracks[tid] = st
                pending = self._pending_past.pop(tid, None)
                if pending is not None:
                    self._prepend(st, pending)
                if tid not in self.entry_order:
                    self.entry_order.append(tid)
            elif t <= st.last_t:
                continue  # not later than the track's last sample: out of order, ignored
            st.role = self._role(tid, roles[k], float(friendly[k]))
            live.append((k, st))

        first = {st.track_id: not st.hist for _, st in live}
        hist = {st.track_id: st.push_history(t, xy[k], keep_s) for k, st in live}
        guards = [(k, st) for k, st in live if st.role == "guard"]
        for k, st in guards:
            ht, hxy = hist[st.track_id]
            v = lagged_velocity(np.array([t]), xy[k][None], ht, hxy, m.heading_smooth_s)
            st.heading = float(_hold_heading(v, m.heading_min_speed, st.heading)[0])
            st.last_t, st.xy = t, xy[k].copy()
        # a guard is on site while his latest sample is at most guard_time_tolerance s old
        on_site = [g for g in self.tracks.values()
                   if g.role == "guard" and t - g.last_t <= m.guard_time_tolerance]
        gv, _ = guard_view(self.ctx, np.array([g.xy for g in on_site]).reshape(-1, 1, 2),
                           np.array([g.heading for g in on_site]).reshape(-1, 1),
                           np.ones((len(on_site), 1), bool))

        scored = [(k, st) for k, st in live if st.role not in ("guard", "robot")]
        for k, st in scored:
            self._accumulate(st, t, xy[k], hist[st.track_id], gv, first[st.track_id])
        for k, st in live:
            st.last_t = max(st.last_t, t)
            st.xy = xy[k].copy()
            st.vel = vel[k].copy()

        events: list[AlertEvent] = []
        for _, st in scored:
            ev = self._verdict(st, t)
            if ev is not None:
                events.append(ev)
        for _, st in live:
            if st.role in ("guard", "robot") and st.alerted:
                st.alerted = False
                events.append(self._event("cleared", st, t, "now a friendly"))
        for tid in [i for i, p in self._pending_past.items()
                    if t - p[-1, 0] > self.params.track_timeout_s]:
            del self._pending_past[tid]
        for tid in [i for i, s in self.tracks.items() if t - s.last_t > self.params.track_timeout_s]:
            st = self.tracks.pop(tid)
            if st.alerted:
                events.append(self._event("cleared", st, t, "track lost"))
        return events

    def add_past(self, past: np.ndarray) -> None:
        """Rows (n, 4) t, track_id, x, y from before tracks were reported (a TrackSet's
        ``past``): prepended to the path of a known track, kept for one not seen yet."""
        past = np.asarray(past, dtype=float).reshape(-1, 4)
        past = past[np.all(np.isfinite(past), axis=1)]
        for tid_f in np.unique(past[:, 1]).tolist():
            tid = int(tid_f)
            rows = past[past[:, 1] == tid_f]
            rows = rows[np.argsort(rows[:, 0], kind="stable")]
            st = self.tracks.get(tid)
            if st is not None:
                self._prepend(st, rows)
            else:
                old = self._pending_past.get(tid)
                self._pending_past[tid] = rows if old is None else np.concatenate([old, rows])

    def _prepend(self, st: TrackState, rows: np.ndarray) -> None:
        g = self.grid
        inside = g.in_bounds(g.world_to_cell(rows[:, 2:4]))
        rows = rows[inside & (rows[:, 0] < st.first_t)]
        if rows.shape[0] == 0:
            return
        st.first_t = float(rows[0, 0])
        head: list[np.ndarray] = []
        for pf in free_point(g, rows[:, 2:4]):
            head = append_path(head, pf, self.params.metric)
        path = head + st.path
        while len(path) > self.params.metric.path_max_points:
            path = path[::2] + ([path[-1]] if len(path) % 2 == 0 else [])
        st.path = path

    def _free_xy(self, p: np.ndarray) -> np.ndarray:
        return free_point(self.grid, np.asarray(p, float).reshape(1, 2))[0]

    def _accumulate(self, st: TrackState, t: float, p: np.ndarray,
                    hist: tuple[np.ndarray, np.ndarray], guards: GuardView, first: bool) -> None:
        m = self.params.metric
        ht, hxy = hist
        w = np.array([0.0 if first else min(t - st.last_t, m.max_dt_s)])
        v = np.hypot(*lagged_velocity(np.array([t]), p[None], ht, hxy, m.speed_lag_s).T)
        step = np.array([0.0 if first else float(np.hypot(*(p - st.xy)))])
        st.sums.add(sample_terms(self.ctx, m, p[None], w, v, step, guards,
                                 None if first else st.sums.was_moving), m)
        st.path = append_path(st.path, self._free_xy(p), m)
        end = st.path[-1]
        if st.route[0] is None or not np.array_equal(st.route[0], end) or len(st.path) < 2:
            st.route = (end, path_metrics(self.ctx, m, st.path, conformity=False)[0])
        tm = st.sums.fill(TrackMetrics(st.sums.n, t - st.first_t), m)
        d = finish(tm, st.route[1], math.nan).to_dict()
        st.current = {k: v for k, v in d.items() if k != "missing"}  # numbers (None: missing)

    def _verdict(self, st: TrackState, t: float) -> AlertEvent | None:
        cal = self.calibration
        st.score = cal.score(st.metrics())
        margin = self.params.alert_margin
        if not st.alerted:
            if st.duration_s >= self.params.min_duration_s and st.score >= cal.threshold + margin:
                st.alerted = True
                return self._event("raised", st, t)
        elif st.score <= cal.threshold - margin and st.duration_s >= self.params.min_duration_s:
            # (a restored alert's track rebuilds its score first, as a new one does to raise)
            st.alerted = False
            return self._event("cleared", st, t, "score fell below threshold")
        return None

    def _event(self, kind: str, st: TrackState, t: float, reason: str = "") -> AlertEvent:
        target = self.intercept_target(st.track_id) if kind == "raised" else None
        return AlertEvent(kind, st.track_id, t, st.score, st.metrics(), target, reason,
                          self.calibration.explain(st.metrics()))

    # ---- queries ----------------------------------------------------------------------------
    def verdict(self, track_id: int) -> str:
        st = self.tracks[int(track_id)]
        if st.role in ("guard", "robot"):
            return "friendly"
        return self.calibration.verdict(st.score) if np.isfinite(st.score) else "unknown"

    def conformity(self, track_id: int) -> float:
        """Dark-path conformity of the decimated path so far (NaN when not computable)."""
        st = self.tracks[int(track_id)]
        return path_metrics(self.ctx, self.params.metric, st.path)[1]

    def alerted_targets(self, now: float) -> list[tuple[int, float, tuple[float, float], float]]:
        """(track id, its last time, intercept target, score) of every alerted track seen
        within TRACK_FRESH_S of ``now``: a stale track has no fresh prediction, the robot keeps
        its goal."""
        out = []
        for tid, st in list(self.tracks.items()):
            if st.alerted and st.last_t >= now - TRACK_FRESH_S:
                xy = self.intercept_target(tid)
                if xy is not None:
                    out.append((tid, st.last_t, xy, float(st.score)))
        return out

    def intercept_target(self, track_id: int) -> tuple[float, float] | None:
        """Where the track is predicted ``intercept_horizon_s`` ahead at constant velocity,
        snapped to the nearest free cell reachable from its current cell (cell centre, m)."""
        st = self.tracks.get(int(track_id))
        if st is None:
            return None
        g = self.grid
        here = g.world_to_cell(self._free_xy(st.xy))
        label = int(self._labels[here[0], here[1]])
        ahead = st.xy + st.vel * self.params.intercept_horizon_s
        x0, x1, y0, y1 = g.extent
        eps = g.resolution * 1e-6
        ahead = np.array([np.clip(ahead[0], x0, x1 - eps), np.clip(ahead[1], y0, y1 - eps)])
        rc = g.world_to_cell(ahead)
        if self._labels[rc[0], rc[1]] != label:
            idx = self._snap_cache.get(label)
            if idx is None:
                from scipy.ndimage import distance_transform_edt

                _, idx = distance_transform_edt(self._labels != label, return_indices=True)
                if len(self._snap_cache) > 8:
                    self._snap_cache.clear()
                self._snap_cache[label] = idx
            rc = np.array([idx[0][rc[0], rc[1]], idx[1][rc[0], rc[1]]])
        x, y = g.cell_to_world(rc)
        return float(x), float(y)

    def state(self) -> list[dict]:
        """Every track: id, role, score, verdict, alerted, running metrics, each feature's
        contribution to the score, intercept."""
        out = []
        for tid, st in self.tracks.items():
            out.append(
                {
                    "track_id": tid,
                    "role": st.role,
                    "score": st.score if np.isfinite(st.score) else None,
                    "verdict": self.verdict(tid),
                    "alerted": st.alerted,
                    "metrics": st.metrics(),
                    "contributions": self.calibration.explain(st.metrics()) if st.current else {},
                    "intercept": self.intercept_target(tid) if st.alerted else None,
                }
            )
        return out
