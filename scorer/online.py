"""The online scorer: running covert metrics per track, verdicts, alerts with hysteresis and
intercept targets. Pure: the service feeds it track-set updates and publishes what it returns.

Roles, in order of precedence: an operator override (:meth:`OnlineScorer.set_role`); a role
given in the update other than ``unknown``; friendly evidence (a number in [0, 1] per track)
at or above ``guard_evidence_threshold`` -> guard; where ``second_entry_is_intruder`` is set,
the paper's rule: the first entity to enter is the guard, the second the intruder. Guards and
the robot are friendlies; everyone else is scored.

Running metrics (bounded memory per track): time-weighted sums for mean sentry proximity, time
in view and general visibility (weights: the time since the track's previous update, capped at
``max_dt_s``), speed sums and a bounded window for the median, and a decimated path (for the
dark-path conformity, computed on demand). Sentry metrics count only the time some guard was
on site, and stay missing (NaN / None) when none was.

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

from darkpath.scorer.classifier import Calibration
from darkpath.scorer.dark_path import dark_path, path_conformity
from darkpath.scorer.grid import MapError, OccupancyGrid, free_components, snap_to_free
from darkpath.scorer.metrics import MetricParams
from darkpath.scorer.visibility import sentry_proximity_pairs

__all__ = ["ROLES", "AlertEvent", "OnlineParams", "OnlineScorer", "TrackState"]

ROLES = ("guard", "intruder", "robot", "unknown")


@dataclass(frozen=True)
class OnlineParams:
    metric: MetricParams = field(default_factory=MetricParams)
    min_duration_s: float = 5.0
    alert_margin: float = 0.05
    guard_evidence_threshold: float = 0.5
    second_entry_is_intruder: bool = False
    intercept_horizon_s: float = 3.0
    max_dt_s: float = 1.0
    track_timeout_s: float = 10.0
    speed_window: int = 300
    path_spacing_m: float = 0.3
    path_max_points: int = 400


@dataclass
class AlertEvent:
    kind: str  # "raised" | "cleared"
    track_id: int
    t: float
    score: float
    metrics: dict
    intercept: tuple[float, float] | None = None
    reason: str = ""


@dataclass
class TrackState:
    track_id: int
    first_t: float
    last_t: float
    xy: np.ndarray
    vel: np.ndarray
    role: str = "unknown"
    heading: float = math.nan
    alerted: bool = False
    score: float = math.nan
    w_total: float = 0.0
    w_guard: float = 0.0
    s_prox: float = 0.0
    s_seen: float = 0.0
    s_vis: float = 0.0
    s_speed: float = 0.0
    s_slow: float = 0.0
    s_stopped: float = 0.0
    speeds: deque = field(default_factory=deque)
    path: list = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        return self.last_t - self.first_t

    def metrics(self) -> dict:
        def ratio(a: float, b: float) -> float | None:
            return a / b if b > 0 else None

        return {
            "duration_s": self.duration_s,
            "mean_sentry_proximity": ratio(self.s_prox, self.w_guard),
            "time_in_view_fraction": ratio(self.s_seen, self.w_guard),
            "time_in_view_s": self.s_seen if self.w_guard > 0 else None,
            "mean_general_visibility": ratio(self.s_vis, self.w_total),
            "mean_speed": ratio(self.s_speed, self.w_total),
            "median_speed": float(np.median(self.speeds)) if self.speeds else None,
            "slow_fraction": ratio(self.s_slow, self.w_total),
            "stopped_fraction": ratio(self.s_stopped, self.w_total),
        }


class OnlineScorer:
    def __init__(
        self,
        grid: OccupancyGrid,
        vhat: np.ndarray | None,
        calibration: Calibration | None = None,
        params: OnlineParams | None = None,
    ) -> None:
        if not grid.free.any():
            raise MapError("the map has no free cells")
        self.grid = grid
        self.vhat = None if vhat is None else np.asarray(vhat, dtype=float)
        if self.vhat is not None and self.vhat.shape != grid.shape:
            raise ValueError(f"vhat has shape {self.vhat.shape}, the map {grid.shape}")
        self.calibration = calibration or Calibration.default()
        self.params = params or OnlineParams()
        self.tracks: dict[int, TrackState] = {}
        self.overrides: dict[int, str] = {}
        self.entry_order: list[int] = []
        self.dropped_outside = 0
        self._labels = free_components(grid)
        self._snap_cache: dict[int, np.ndarray] = {}
        self._pending_past: dict[int, np.ndarray] = {}
        m = self.params.metric
        self._d_max = m.d_max or float(np.hypot(*grid.shape) * grid.resolution)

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
        ok &= self.grid.in_bounds(self.grid.world_to_cell(np.where(ok[:, None], xy, 0.0)))
        self.dropped_outside += int((~ok).sum())

        live = []
        for k in np.flatnonzero(ok):
            tid = int(ids[k])
            st = self.tracks.get(tid)
            if st is None:
                st = TrackState(tid, t, t, xy[k].copy(), vel[k].copy())
                st.speeds = deque(maxlen=self.params.speed_window)
                self.tracks[tid] = st
                pending = self._pending_past.pop(tid, None)
                if pending is not None:
                    self._prepend(st, pending)
                if tid not in self.entry_order:
                    self.entry_order.append(tid)
            st.role = self._role(tid, roles[k], float(friendly[k]))
            live.append((k, st))

        guards = [(k, st) for k, st in live if st.role == "guard"]
        for k, st in guards:
            speed = float(np.hypot(*vel[k]))
            if speed >= self.params.metric.heading_min_speed:
                st.heading = math.atan2(vel[k, 1], vel[k, 0])
        gpos = np.array([self._free_xy(xy[k]) for k, _ in guards]).reshape(-1, 2)
        ghead = np.array([st.heading for _, st in guards])

        scored = [(k, st) for k, st in live if st.role not in ("guard", "robot")]
        for k, st in scored:
            self._accumulate(st, t, xy[k], vel[k], gpos, ghead)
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
        for p in rows[:, 2:4]:
            pf = self._free_xy(p)
            if not head or np.hypot(*(pf - head[-1])) >= self.params.path_spacing_m:
                head.append(pf.copy())
        path = head + st.path
        while len(path) > self.params.path_max_points:
            path = path[::2] + ([path[-1]] if len(path) % 2 == 0 else [])
        st.path = path

    def _free_xy(self, p: np.ndarray) -> np.ndarray:
        rc = self.grid.world_to_cell(p)
        if self.grid.occupied[rc[0], rc[1]]:
            return self.grid.cell_to_world(snap_to_free(self.grid, rc)[0])
        return p

    def _accumulate(self, st, t, p, v, gpos, ghead) -> None:
        dt = min(max(t - st.last_t, 0.0), self.params.max_dt_s)
        m = self.params.metric
        pf = self._free_xy(p)
        if dt > 0:
            speed = float(np.hypot(*v))
            st.w_total += dt
            st.s_speed += dt * speed
            st.s_slow += dt * (speed < m.slow_speed)
            st.s_stopped += dt * (speed < m.stopped_speed)
            st.speeds.append(speed)
            if self.vhat is not None:
                rc = self.grid.world_to_cell(pf)
                st.s_vis += dt * float(np.nan_to_num(self.vhat[rc[0], rc[1]]))
            if len(gpos):
                pts = np.repeat(pf[None, :], len(gpos), 0)
                vis, prox = sentry_proximity_pairs(
                    self.grid, gpos, ghead, pts, m.fov, m.max_range, self._d_max
                )
                st.w_guard += dt
                st.s_prox += dt * float(prox.max())
                st.s_seen += dt * float(vis.any())
        if not st.path or np.hypot(*(pf - st.path[-1])) >= self.params.path_spacing_m:
            st.path.append(pf.copy())
            if len(st.path) > self.params.path_max_points:
                st.path = st.path[::2] + ([st.path[-1]] if len(st.path) % 2 == 0 else [])

    def _verdict(self, st: TrackState, t: float) -> AlertEvent | None:
        cal = self.calibration
        st.score = cal.score(st.metrics())
        margin = self.params.alert_margin
        if not st.alerted:
            if st.duration_s >= self.params.min_duration_s and st.score >= cal.threshold + margin:
                st.alerted = True
                return self._event("raised", st, t)
        elif st.score <= cal.threshold - margin:
            st.alerted = False
            return self._event("cleared", st, t, "score fell below threshold")
        return None

    def _event(self, kind: str, st: TrackState, t: float, reason: str = "") -> AlertEvent:
        target = self.intercept_target(st.track_id) if kind == "raised" else None
        return AlertEvent(kind, st.track_id, t, st.score, st.metrics(), target, reason)

    # ---- queries ----------------------------------------------------------------------------
    def verdict(self, track_id: int) -> str:
        st = self.tracks[int(track_id)]
        if st.role in ("guard", "robot"):
            return "friendly"
        return self.calibration.verdict(st.score) if np.isfinite(st.score) else "unknown"

    def conformity(self, track_id: int) -> float:
        """Dark-path conformity of the decimated path so far (NaN when not computable)."""
        st = self.tracks[int(track_id)]
        if self.vhat is None or len(st.path) < 2:
            return math.nan
        pts = np.array(st.path)
        try:
            dark = dark_path(self.grid, pts[0], pts[-1], self.vhat, self.params.metric.alpha)
            short = dark_path(self.grid, pts[0], pts[-1], None, 0.0)
        except MapError:
            return math.nan
        return path_conformity(pts, dark.xy, short.xy, self.params.metric.min_path_separation)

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
        """Every track: id, role, score, verdict, alerted, running metrics, intercept."""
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
                    "intercept": self.intercept_target(tid) if st.alerted else None,
                }
            )
        return out
