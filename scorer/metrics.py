"""Per-track covert metrics (PAPER.md §4-5): ONE implementation, used by the offline scorer
(a whole track at once), the online scorer (a track fed sample by sample), replay and
calibration. Every metric is a ratio of running sums over a track's samples i, so the two
ways of feeding agree to rounding. Per sample:

- w_i = min(t_i - t_{i-1}, max_dt_s), w_0 = 0: the time the sample stands for;
- v_i = |p_i - p(t_i - speed_lag_s)| / speed_lag_s: the speed over the past lag (causal;
  clamped at the track's first sample; 1 s: 5 cm of tracking jitter moves a standing person
  by about 0.07 m/s); moving_i with hysteresis: a moving person has stopped when
  v_i < stopped_speed, a stopped one moves again when v_i >= start_speed, in between the
  state holds (the first sample: moving when v_0 >= stopped_speed), so that tracking
  jitter about one threshold makes no stops;
- d_i = |p_i - p_{i-1}|: the step length;
- V̂_i the normalised generalized visibility at the cell, q_i its quantile among the map's
  free cells (0 the darkest, 1 the most open: the same meaning on every site);
- cover_i: the cell lies within cover_m of an obstacle (or the map edge);
- for a guard g on site (a guard sample within guard_time_tolerance s before t_i): seen_i
  (the sentry-visibility rule, PAPER.md §4), proximity_i = clip(1 - dist/d_max, 0, 1) where
  seen, else 0 (the largest over guards), and watched_i: the point lies inside the guard's
  field of view, obstacles ignored (the guard looks towards the spot, whether or not a wall
  is in between). A guard faces its direction of motion, from its displacement over
  heading_smooth_s (causal), held while slower than heading_min_speed, all round before it
  first moves.

Metrics (G = the samples with a guard on site; Σ_A w means Σ over samples in A of w_i):

- mean_sentry_proximity = Σ_G w·proximity / Σ_G w (the paper's sentry metric);
- time_in_view_fraction = Σ_G w·seen / Σ_G w; time_in_view_s = Σ_G w·seen;
- mean_general_visibility = Σ w·V̂ / Σ w (the paper's general metric); mean_visibility_quantile
  likewise with q;
- gaze_contingency = Σ_{G,¬watched} w·moving / Σ_{G,¬watched} w
  - Σ_{G,watched} w·moving / Σ_{G,watched} w: moving while the guard looks away, stopping
  while he looks (about 0 for someone who ignores the guard); missing unless both sides
  hold at least min_gaze_s;
- watched_fraction = Σ_G w·watched / Σ_G w;
- hidden_stop_fraction = Σ_G w·¬moving·watched·¬seen / Σ_G w: standing still where the guard
  looks but cannot see (behind cover from him), over the time a guard was on site;
- cover_stop_fraction = Σ w·¬moving·cover·[q < dark_quantile] / Σ w: time stopped in a dark
  cell next to cover, over the track's time;
- open_stop_fraction = Σ w·¬moving·¬(cover·[q < dark_quantile]) / Σ w: time stopped anywhere
  else (in the open, or in a lit spot); a hider stops where he cannot be seen, a passer-by
  wherever something holds him (cover_stop_fraction + open_stop_fraction = stopped_fraction);
- cover_fraction = Σ w·cover·[q < dark_quantile] / Σ w: time in dark cells next to cover,
  moving or not;
- watched_stop_contrast = Σ_{G,¬moving} w·watched / Σ_{G,¬moving} w
  - Σ_{G,moving} w·watched / Σ_{G,moving} w: how much more the guard looks towards him while
  he stands than while he moves (the other side of gaze_contingency: normalised by his own
  stopping and moving time, not the guard's looking time); missing unless each side holds
  at least min_gaze_s;
- sight_contingency = Σ_{G,¬seen} w·moving / Σ_{G,¬seen} w - Σ_{G,seen} w·moving / Σ_{G,seen} w:
  moving while the guard cannot see him (out of his view or behind cover), standing while he
  can (gaze_contingency with the sentry-visibility rule in place of the field of view);
  missing unless both sides hold at least min_gaze_s;
- cover_stop_share = (stops that begin in a dark cell next to cover) / stops: where he
  chooses to stop, one count per stop however long (missing without a stop);
- track_exposure = Σ d·q / Σ d (exposure per metre walked); route_exposure the same along
  the shortest route between the track's first and last points; relative_exposure =
  track_exposure - route_exposure (below 0: darker than the direct way; the dark path);
- dark_path_conformity: :func:`scorer.dark_path.path_conformity` of the track's decimated
  path between its own end points;
- mean_speed = Σ w·v / Σ w; moving_speed = Σ_{moving} w·v / Σ_{moving} w; slow_fraction,
  stopped_fraction = Σ w·[v < slow_speed] / Σ w, Σ w·¬moving / Σ w; stops_per_min = 60 ·
  (number of moving -> stopped transitions) / Σ w; mean_stop_s = Σ w·¬moving / stops.

The two path metrics use the track's decimated path (a point kept every path_spacing_m, at
most path_max_points, halved when full). A metric that cannot be computed is NaN, reported
as missing (None in JSON), never as zero. Points in an obstacle cell are read at the nearest
free cell; points within NEAR_MAP_M outside the map are moved onto its edge; a track's points
farther out are left out and counted (``off_map_samples``) while fewer than half its points,
else MapError (the wrong map, most likely); a guard farther out is absent at those times.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields

import numpy as np
from scipy.ndimage import distance_transform_edt

from darkpath.scorer.dark_path import DEFAULT_ALPHA, dark_path, path_conformity
from darkpath.scorer.grid import MapError, OccupancyGrid, snap_to_free
from darkpath.scorer.visibility import sentry_proximity_pairs

__all__ = [
    "NEAR_MAP_M",
    "GuardTrack",
    "GuardView",
    "MapContext",
    "MetricParams",
    "Sums",
    "TrackMetrics",
    "append_path",
    "clamp_near_map",
    "guard_view",
    "headings_from_track",
    "lagged_velocity",
    "map_context",
    "moving_states",
    "path_metrics",
    "sample_terms",
    "speeds",
    "step_weights",
    "track_metrics",
]

NEAR_MAP_M = 1.0


@dataclass(frozen=True)
class MetricParams:
    """fov radians; max_range / d_max metres (d_max None: the map's diagonal); a guard is on
    site at t when one of its samples lies within guard_time_tolerance s before t; headings
    from the motion over heading_smooth_s, held while slower than heading_min_speed m/s;
    speeds over speed_lag_s; slow below slow_speed; stopped below stopped_speed m/s, moving
    again from start_speed; sample
    weights capped at max_dt_s; cover within cover_m of an obstacle; dark below the
    dark_quantile of the site's visibility; gaze contingency needs min_gaze_s each side;
    decimated path every path_spacing_m, at most path_max_points; α of the dark path."""

    fov: float = math.pi
    max_range: float | None = None
    d_max: float | None = None
    guard_time_tolerance: float = 0.5
    heading_smooth_s: float = 1.0
    heading_min_speed: float = 0.2
    speed_lag_s: float = 1.0
    slow_speed: float = 0.5
    stopped_speed: float = 0.15
    start_speed: float = 0.25
    max_dt_s: float = 1.0
    cover_m: float = 0.75
    dark_quantile: float = 0.5
    min_gaze_s: float = 2.0
    path_spacing_m: float = 0.3
    path_max_points: int = 400
    alpha: float = DEFAULT_ALPHA
    min_path_separation: float = 0.5


@dataclass(frozen=True)
class GuardTrack:
    """A guard's track; heading (N,) radians, or None to derive it from the motion."""

    t: np.ndarray
    xy: np.ndarray
    heading: np.ndarray | None = None


@dataclass(frozen=True)
class MapContext:
    """What the metrics read from the map: V̂ (NaN at obstacles; None when unknown), its
    quantile q among free cells, the cover mask and d_max."""

    grid: OccupancyGrid
    vhat: np.ndarray | None
    quantile: np.ndarray | None
    cover: np.ndarray
    d_max: float


def map_context(grid: OccupancyGrid, vhat: np.ndarray | None, params: MetricParams) -> MapContext:
    if not grid.free.any():
        raise MapError("the map has no free cells")
    q = None
    if vhat is not None:
        vhat = np.asarray(vhat, dtype=float)
        if vhat.shape != grid.shape:
            raise ValueError(f"vhat has shape {vhat.shape}, the map {grid.shape}")
        vals = np.sort(vhat[grid.free & np.isfinite(vhat)])
        q = np.zeros(grid.shape)
        if len(vals):
            v = np.nan_to_num(vhat, nan=0.0)
            q = (np.searchsorted(vals, v, "left") + np.searchsorted(vals, v, "right")) / (2.0 * len(vals))
    # distance from each cell centre to the nearest obstacle cell; outside the map counts
    dist = distance_transform_edt(np.pad(grid.free, 1, constant_values=False))[1:-1, 1:-1]
    cover = grid.free & (dist * grid.resolution <= params.cover_m + grid.resolution / 2)
    d_max = params.d_max or float(np.hypot(*grid.shape) * grid.resolution)
    return MapContext(grid, vhat, q, cover, d_max)


@dataclass
class TrackMetrics:
    n_samples: int
    duration_s: float
    mean_sentry_proximity: float = math.nan
    time_in_view_fraction: float = math.nan
    time_in_view_s: float = math.nan
    mean_general_visibility: float = math.nan
    mean_visibility_quantile: float = math.nan
    gaze_contingency: float = math.nan
    watched_fraction: float = math.nan
    hidden_stop_fraction: float = math.nan
    cover_stop_fraction: float = math.nan
    open_stop_fraction: float = math.nan
    cover_fraction: float = math.nan
    watched_stop_contrast: float = math.nan
    sight_contingency: float = math.nan
    cover_stop_share: float = math.nan
    track_exposure: float = math.nan
    route_exposure: float = math.nan
    relative_exposure: float = math.nan
    dark_path_conformity: float = math.nan
    mean_speed: float = math.nan
    moving_speed: float = math.nan
    slow_fraction: float = math.nan
    stopped_fraction: float = math.nan
    stops_per_min: float = math.nan
    mean_stop_s: float = math.nan
    off_map_samples: int = 0  # samples farther than NEAR_MAP_M outside the map, left out
    guard_samples_off_map: int = 0  # guard samples beyond the near-map margin, taken as absent
    missing: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        """JSON-ready: NaN -> None, and ``missing`` names them."""
        out = {}
        for k, v in asdict(self).items():
            out[k] = None if isinstance(v, float) and not math.isfinite(v) else v
        out["missing"] = [
            f.name
            for f in fields(self)
            if isinstance(getattr(self, f.name), float) and not math.isfinite(getattr(self, f.name))
        ]
        return out


# ---- per-sample terms -----------------------------------------------------------------------


def _check_track(t: np.ndarray, xy: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float).reshape(-1)
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) != len(t):
        raise ValueError(f"{what}: need t (N,) and xy (N, 2), got {t.shape} and {xy.shape}")
    if len(t) == 0:
        raise ValueError(f"{what}: empty track")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(xy))):
        raise ValueError(f"{what}: NaN or infinite time or position")
    if np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise ValueError(f"{what}: times must be strictly increasing (t={t[k]} then t={t[k + 1]})")
    return t, xy


def step_weights(t: np.ndarray, max_dt: float, t_prev: float | None = None) -> np.ndarray:
    """w_i = min(t_i - t_{i-1}, max_dt); the first sample (no t_prev) weighs 0."""
    t = np.asarray(t, dtype=float)
    prev = np.concatenate([[t[0] if t_prev is None else t_prev], t[:-1]])
    return np.minimum(t - prev, max_dt)


def lagged_velocity(tq: np.ndarray, xyq: np.ndarray, t_hist: np.ndarray, xy_hist: np.ndarray,
                    lag_s: float) -> np.ndarray:
    """Velocity (N, 2) at times tq: (p(tq) - p(tq - lag)) / (tq - (tq - lag)), the earlier
    position interpolated in the history (clamped at its first sample); 0 at the first."""
    ta = np.maximum(np.asarray(tq, float) - lag_s, t_hist[0])
    pa = np.stack([np.interp(ta, t_hist, xy_hist[:, 0]), np.interp(ta, t_hist, xy_hist[:, 1])], 1)
    dt = tq - ta
    return np.where(dt[:, None] > 0, (xyq - pa) / np.where(dt > 0, dt, 1.0)[:, None], 0.0)


def speeds(t: np.ndarray, xy: np.ndarray, lag_s: float = 0.5) -> np.ndarray:
    """Speed (N,) m/s over the past lag_s (keeps tracking jitter out)."""
    t, xy = np.asarray(t, float), np.asarray(xy, float)
    return np.hypot(*lagged_velocity(t, xy, t, xy, lag_s).T)


def headings_from_track(
    t: np.ndarray, xy: np.ndarray, smooth_s: float = 1.0, min_speed: float = 0.2
) -> np.ndarray:
    """A guard's heading (N,) radians from its displacement over the past smooth_s; held at the
    last moving heading while slower than min_speed; NaN before it first moves (facing
    unknown: treated as all round)."""
    t, xy = _check_track(t, xy, "guard track")
    return _hold_heading(lagged_velocity(t, xy, t, xy, smooth_s), min_speed, math.nan)


def _hold_heading(v: np.ndarray, min_speed: float, last: float) -> np.ndarray:
    moving = np.hypot(v[:, 0], v[:, 1]) >= min_speed
    head = np.where(moving, np.arctan2(v[:, 1], v[:, 0]), np.nan)
    idx = np.maximum.accumulate(np.where(moving, np.arange(len(v)), -1))
    return np.where(idx >= 0, head[np.maximum(idx, 0)], last)


@dataclass(frozen=True)
class GuardView:
    """Guards against N samples: positions (G, N, 2) in free cells, headings (G, N), on site
    (G, N)."""

    xy: np.ndarray
    heading: np.ndarray
    present: np.ndarray

    @staticmethod
    def none(n: int) -> GuardView:
        return GuardView(np.zeros((0, n, 2)), np.zeros((0, n)), np.zeros((0, n), bool))


def guard_view(ctx: MapContext, xy: np.ndarray, heading: np.ndarray, present: np.ndarray
               ) -> tuple[GuardView, int]:
    """Guard positions moved onto the map and into free cells; those farther off are absent
    (counted, returned second)."""
    grid = ctx.grid
    g, n = present.shape
    flat = clamp_near_map(grid, xy.reshape(-1, 2))
    near = grid.in_bounds(grid.world_to_cell(flat)).reshape(g, n)
    off = int(np.count_nonzero(present & ~near))
    present = present & near
    flat = np.where(near.reshape(-1, 1), flat, grid.cell_to_world(np.zeros((1, 2), int)))
    cells = grid.world_to_cell(flat)
    free = grid.free[cells[:, 0], cells[:, 1]]
    flat = np.where(free[:, None], flat, grid.cell_to_world(snap_to_free(grid, cells)))
    return GuardView(flat.reshape(g, n, 2), heading, present), off


def moving_states(v: np.ndarray, p: MetricParams, before: bool | None = None) -> np.ndarray:
    """moving_i (N,) bool from speeds v (module docstring); ``before``: the state at the
    sample before the first (None: v[0] is the track's first sample)."""
    v = np.asarray(v, dtype=float)
    event = np.where(v >= p.start_speed, 1, np.where(v < p.stopped_speed, -1, 0))
    if before is None and len(v):
        event[0] = 1 if v[0] >= p.stopped_speed else -1
    idx = np.maximum.accumulate(np.where(event != 0, np.arange(len(v)), -1))
    held = bool(before) if before is not None else False
    return np.where(idx >= 0, event[np.maximum(idx, 0)] > 0, held)


def sample_terms(ctx: MapContext, p: MetricParams, xy: np.ndarray, w: np.ndarray,
                 v: np.ndarray, step: np.ndarray, guards: GuardView,
                 moving_before: bool | None = None) -> dict[str, np.ndarray]:
    """Per-sample terms (module docstring) of N samples at positions xy (N, 2) on the map;
    ``moving_before`` the moving state of the sample before them (None: they start the track)."""
    grid = ctx.grid
    cells = grid.world_to_cell(xy)
    in_free = grid.free[cells[:, 0], cells[:, 1]]
    cells = snap_to_free(grid, cells)
    free_xy = np.where(in_free[:, None], xy, grid.cell_to_world(cells))
    n = len(xy)
    moving = moving_states(v, p, moving_before)
    terms = {"w": w, "v": v, "step": step, "moving": moving.astype(float),
             "cover": ctx.cover[cells[:, 0], cells[:, 1]].astype(float)}
    if ctx.vhat is not None and ctx.quantile is not None:
        terms["vhat"] = np.nan_to_num(ctx.vhat[cells[:, 0], cells[:, 1]])
        terms["q"] = ctx.quantile[cells[:, 0], cells[:, 1]]
    present = np.zeros(n, bool)
    seen = np.zeros(n, bool)
    watched = np.zeros(n, bool)
    prox = np.zeros(n)
    for k in range(len(guards.present)):
        on = guards.present[k]
        if not on.any():
            continue
        gxy, head = guards.xy[k][on], guards.heading[k][on]
        vis, pr = sentry_proximity_pairs(grid, gxy, head, free_xy[on], p.fov, p.max_range, ctx.d_max)
        d = free_xy[on] - gxy
        dist = np.hypot(d[:, 0], d[:, 1])
        off_axis = np.abs(np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - np.nan_to_num(head)))))
        inside = ~np.isfinite(head) | (dist == 0) | (off_axis <= p.fov / 2)
        if p.max_range is not None:
            inside &= dist <= p.max_range
        present |= on
        seen[on] |= vis
        watched[on] |= inside
        prox[on] = np.maximum(prox[on], pr)
    terms.update(present=present.astype(float), seen=seen.astype(float),
                 watched=watched.astype(float), prox=prox)
    return terms


@dataclass
class Sums:
    """Running sums of a track's sample terms (the state the online scorer keeps)."""

    n: int = 0
    w: float = 0.0
    vhat: float = 0.0
    q: float = 0.0
    speed: float = 0.0
    slow: float = 0.0
    stopped: float = 0.0
    w_moving: float = 0.0
    speed_moving: float = 0.0
    stops: int = 0
    cover_stops: int = 0
    cover_stop: float = 0.0
    dark_cover: float = 0.0
    length: float = 0.0
    exposure: float = 0.0
    w_guard: float = 0.0
    prox: float = 0.0
    seen: float = 0.0
    w_watched: float = 0.0
    moving_watched: float = 0.0
    w_away: float = 0.0
    guard_moving: float = 0.0
    moving_away: float = 0.0
    moving_seen: float = 0.0
    hidden_stop: float = 0.0
    was_moving: bool = True
    has_vhat: bool = False

    def add(self, terms: dict[str, np.ndarray], p: MetricParams) -> None:
        w, v, mv = terms["w"], terms["v"], terms["moving"]
        st = 1.0 - mv
        if self.n == 0 and len(mv):
            self.was_moving = bool(mv[0] > 0)  # a track that starts standing made no stop
        self.n += len(w)
        self.w += float(np.sum(w))
        self.speed += float(np.sum(w * v))
        self.slow += float(np.sum(w * (v < p.slow_speed)))
        self.stopped += float(np.sum(w * st))
        self.w_moving += float(np.sum(w * mv))
        self.speed_moving += float(np.sum(w * mv * v))
        prev = np.concatenate([[1.0 if self.was_moving else 0.0], mv[:-1]])
        onset = (prev > 0) & (mv == 0)
        self.stops += int(np.sum(onset))
        self.was_moving = bool(mv[-1] > 0) if len(mv) else self.was_moving
        if "q" in terms:
            self.has_vhat = True
            q = terms["q"]
            self.vhat += float(np.sum(w * terms["vhat"]))
            self.q += float(np.sum(w * q))
            dark_cover = terms["cover"] * (q < p.dark_quantile)
            self.cover_stop += float(np.sum(w * st * dark_cover))
            self.dark_cover += float(np.sum(w * dark_cover))
            self.cover_stops += int(np.sum(onset * dark_cover))
            self.length += float(np.sum(terms["step"]))
            self.exposure += float(np.sum(terms["step"] * q))
        g = terms["present"]
        wg = w * g
        wa = wg * terms["watched"]
        wb = wg - wa
        self.w_guard += float(np.sum(wg))
        self.prox += float(np.sum(wg * terms["prox"]))
        self.seen += float(np.sum(wg * terms["seen"]))
        self.w_watched += float(np.sum(wa))
        self.moving_watched += float(np.sum(wa * mv))
        self.w_away += float(np.sum(wb))
        self.guard_moving += float(np.sum(wg * mv))
        self.moving_away += float(np.sum(wb * mv))
        self.moving_seen += float(np.sum(wg * terms["seen"] * mv))
        self.hidden_stop += float(np.sum(wa * st * (1.0 - terms["seen"])))

    def fill(self, m: TrackMetrics, p: MetricParams) -> TrackMetrics:
        def ratio(a: float, b: float) -> float:
            return a / b if b > 0 else math.nan

        if self.w_guard > 0:
            m.mean_sentry_proximity = ratio(self.prox, self.w_guard)
            m.time_in_view_fraction = ratio(self.seen, self.w_guard)
            m.time_in_view_s = self.seen
            m.watched_fraction = ratio(self.w_watched, self.w_guard)
            m.hidden_stop_fraction = ratio(self.hidden_stop, self.w_guard)
            if self.w_watched >= p.min_gaze_s and self.w_away >= p.min_gaze_s:
                m.gaze_contingency = (self.moving_away / self.w_away
                                      - self.moving_watched / self.w_watched)
            w_unseen = self.w_guard - self.seen
            if self.seen >= p.min_gaze_s and w_unseen >= p.min_gaze_s:
                m.sight_contingency = ((self.guard_moving - self.moving_seen) / w_unseen
                                       - self.moving_seen / self.seen)
            guard_stopped = self.w_guard - self.guard_moving
            if guard_stopped >= p.min_gaze_s and self.guard_moving >= p.min_gaze_s:
                m.watched_stop_contrast = ((self.w_watched - self.moving_watched) / guard_stopped
                                           - self.moving_watched / self.guard_moving)
        if self.has_vhat:
            m.mean_general_visibility = ratio(self.vhat, self.w)
            m.mean_visibility_quantile = ratio(self.q, self.w)
            m.cover_stop_fraction = ratio(self.cover_stop, self.w)
            m.open_stop_fraction = ratio(self.stopped - self.cover_stop, self.w)
            m.cover_fraction = ratio(self.dark_cover, self.w)
            m.track_exposure = ratio(self.exposure, self.length)
            m.cover_stop_share = ratio(self.cover_stops, self.stops)
        if self.w > 0:
            m.mean_speed = self.speed / self.w
            m.moving_speed = ratio(self.speed_moving, self.w_moving)
            m.slow_fraction = self.slow / self.w
            m.stopped_fraction = self.stopped / self.w
            m.stops_per_min = 60.0 * self.stops / self.w
            m.mean_stop_s = self.stopped / self.stops if self.stops else 0.0
        return m


# ---- the decimated path ---------------------------------------------------------------------


def append_path(path: list[np.ndarray], pf: np.ndarray, p: MetricParams) -> list[np.ndarray]:
    """Keep pf when at least path_spacing_m from the last kept point; halve when full."""
    if not path or math.hypot(*(pf - path[-1])) >= p.path_spacing_m:
        path.append(np.array(pf, dtype=float))
        if len(path) > p.path_max_points:
            path = path[::2] + ([path[-1]] if len(path) % 2 == 0 else [])
    return path


def free_point(grid: OccupancyGrid, xy: np.ndarray) -> np.ndarray:
    """xy (N, 2) on the map, each in an obstacle cell moved to its nearest free cell's centre."""
    cells = grid.world_to_cell(xy)
    in_free = grid.free[cells[:, 0], cells[:, 1]]
    return np.where(in_free[:, None], xy, grid.cell_to_world(snap_to_free(grid, cells)))


def path_metrics(ctx: MapContext, p: MetricParams, path: Sequence[np.ndarray],
                 conformity: bool = True) -> tuple[float, float]:
    """(route_exposure, dark_path_conformity) of a decimated path (NaN where not computable:
    no V̂, ends less than a metre apart, or in separate free regions)."""
    if ctx.vhat is None or ctx.quantile is None or len(path) < 2:
        return math.nan, math.nan
    pts = np.asarray(path)
    if math.hypot(*(pts[-1] - pts[0])) < 1.0:
        return math.nan, math.nan
    try:
        short = dark_path(ctx.grid, pts[0], pts[-1], None, 0.0)
        dark = dark_path(ctx.grid, pts[0], pts[-1], ctx.vhat, p.alpha) if conformity else None
    except MapError:
        return math.nan, math.nan
    seg = np.hypot(*np.diff(short.xy, axis=0).T)
    q = ctx.quantile[short.cells[1:, 0], short.cells[1:, 1]]
    route = float(np.sum(seg * q) / np.sum(seg)) if seg.sum() > 0 else math.nan
    conf = math.nan
    if dark is not None:
        conf = path_conformity(pts, dark.xy, short.xy, p.min_path_separation)
    return route, conf


def finish(m: TrackMetrics, route: float, conf: float) -> TrackMetrics:
    m.route_exposure = route
    m.dark_path_conformity = conf
    m.relative_exposure = m.track_exposure - route if math.isfinite(route) else math.nan
    m.missing = [k for k, v in m.to_dict().items() if v is None]
    return m


# ---- offline: a whole track -----------------------------------------------------------------


def clamp_near_map(grid: OccupancyGrid, xy: np.ndarray, margin_m: float = NEAR_MAP_M) -> np.ndarray:
    """Points within ``margin_m`` outside the map moved onto its edge (tracking noise at a wall
    or a doorway on the map's boundary); points farther out are left for the caller to reject."""
    x0, x1, y0, y1 = grid.extent
    eps = grid.resolution * 1e-3
    out = np.array(xy, dtype=float, copy=True).reshape(-1, 2)
    near = ((out[:, 0] > x0 - margin_m) & (out[:, 0] < x1 + margin_m)
            & (out[:, 1] > y0 - margin_m) & (out[:, 1] < y1 + margin_m))
    out[near, 0] = np.clip(out[near, 0], x0 + eps, x1 - eps)
    out[near, 1] = np.clip(out[near, 1], y0 + eps, y1 - eps)
    return out


def _guards_at(ctx: MapContext, guards: Sequence[GuardTrack], t: np.ndarray, p: MetricParams
               ) -> tuple[GuardView, int]:
    """Each guard at times t: interpolated position, the heading of its latest sample at or
    before t, on site when that sample is at most guard_time_tolerance s old."""
    n = len(t)
    if not guards:
        return GuardView.none(n), 0
    xy = np.zeros((len(guards), n, 2))
    head = np.full((len(guards), n), np.nan)
    present = np.zeros((len(guards), n), bool)
    for k, g in enumerate(guards):
        gt, gxy = _check_track(g.t, g.xy, "guard track")
        if g.heading is None:
            gh = headings_from_track(gt, gxy, p.heading_smooth_s, p.heading_min_speed)
        else:
            gh = np.asarray(g.heading, dtype=float).reshape(-1)
            if len(gh) != len(gt):
                raise ValueError(f"guard heading has {len(gh)} values for {len(gt)} samples")
        j = np.searchsorted(gt, t, side="right") - 1
        ok = j >= 0
        present[k] = ok & (t - gt[np.maximum(j, 0)] <= p.guard_time_tolerance)
        head[k] = np.where(ok, gh[np.maximum(j, 0)], np.nan)
        xy[k] = np.stack([np.interp(t, gt, gxy[:, 0]), np.interp(t, gt, gxy[:, 1])], 1)
    return guard_view(ctx, xy, head, present)


def track_metrics(
    grid: OccupancyGrid,
    t: np.ndarray,
    xy: np.ndarray,
    guards: Sequence[GuardTrack] = (),
    vhat: np.ndarray | None = None,
    params: MetricParams | None = None,
    conformity: bool = True,
    context: MapContext | None = None,
) -> TrackMetrics:
    """All metrics of one track (module docstring); vhat is the normalised generalized map."""
    p = params or MetricParams()
    ctx = context or map_context(grid, vhat, p)
    t, xy = _check_track(t, xy, "track")
    xy = clamp_near_map(grid, xy)
    inside = grid.in_bounds(grid.world_to_cell(xy))
    off_map = int((~inside).sum())
    if 2 * off_map >= len(t):
        bad = xy[~inside][0]
        raise MapError(
            f"{off_map} of {len(t)} track point(s) outside the map, first "
            f"({bad[0]:.3f}, {bad[1]:.3f}) m; map extent "
            f"{tuple(round(e, 3) for e in grid.extent)} (is this the site's map?)"
        )
    t, xy = t[inside], xy[inside]
    w = step_weights(t, p.max_dt_s)
    v = np.hypot(*lagged_velocity(t, xy, t, xy, p.speed_lag_s).T)
    step = np.concatenate([[0.0], np.hypot(*np.diff(xy, axis=0).T)])
    gv, g_off = _guards_at(ctx, guards, t, p)
    sums = Sums()
    sums.add(sample_terms(ctx, p, xy, w, v, step, gv), p)
    m = sums.fill(TrackMetrics(len(t), float(t[-1] - t[0]), off_map_samples=off_map,
                               guard_samples_off_map=g_off), p)
    path: list[np.ndarray] = []
    for pf in free_point(grid, xy):
        path = append_path(path, pf, p)
    return finish(m, *path_metrics(ctx, p, path, conformity))
