"""Per-track covert metrics (PAPER.md §4-5) from arrays: times t (N,) s and positions xy (N, 2)
metres, plus the guards' tracks.

- mean_sentry_proximity: time-weighted mean over the samples where at least one guard is on
  site of the largest proximity clip(1 - d/d_max, 0, 1) to a guard who sees the point
  (0 where unseen), the guard facing its direction of motion, ±fov/2 (PAPER.md §4).
- time_in_view_fraction / time_in_view_s: time seen by any guard, over the same samples.
- mean_general_visibility: time-weighted mean of V̂ (generalized map / its max) at the track.
- dark_path_conformity: :func:`scorer.dark_path.path_conformity` between the track's own
  first and last points.
- mean_speed, median_speed, slow_fraction, stopped_fraction (PAPER.md §5, "speed of motion").

A metric that cannot be computed (no guard on site during the track, no visibility map, dark
and shortest paths coinciding) is NaN, reported as missing (None in JSON), never as zero.
Points in an obstacle cell (tracking noise) are read at the nearest free cell; points within
NEAR_MAP_M outside the map are moved onto its edge. A track's points farther out are left out
and counted (``off_map_samples``) while they are fewer than half its points, else MapError
(the wrong map, most likely); a guard farther out is absent at those times.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from darkpath.scorer.dark_path import DEFAULT_ALPHA, dark_path, path_conformity
from darkpath.scorer.grid import MapError, OccupancyGrid, snap_to_free
from darkpath.scorer.visibility import sentry_proximity_pairs

__all__ = [
    "GuardTrack",
    "MetricParams",
    "TrackMetrics",
    "headings_from_track",
    "sample_weights",
    "speeds",
    "track_metrics",
]


@dataclass(frozen=True)
class MetricParams:
    """fov radians; max_range / d_max metres (d_max None: the map's diagonal); a guard is on
    site at time t when t is within guard_time_tolerance s of its track; headings from motion
    over heading_smooth_s, held while slower than heading_min_speed m/s; speeds over
    speed_lag_s; slow / stopped below slow_speed / stopped_speed m/s; α of the dark path."""

    fov: float = math.pi
    max_range: float | None = None
    d_max: float | None = None
    guard_time_tolerance: float = 0.5
    heading_smooth_s: float = 1.0
    heading_min_speed: float = 0.2
    speed_lag_s: float = 0.5
    slow_speed: float = 0.5
    stopped_speed: float = 0.15
    alpha: float = DEFAULT_ALPHA
    min_path_separation: float = 0.5


@dataclass(frozen=True)
class GuardTrack:
    """A guard's track; heading (N,) radians, or None to derive it from the motion."""

    t: np.ndarray
    xy: np.ndarray
    heading: np.ndarray | None = None


@dataclass
class TrackMetrics:
    n_samples: int
    duration_s: float
    mean_sentry_proximity: float = math.nan
    time_in_view_fraction: float = math.nan
    time_in_view_s: float = math.nan
    mean_general_visibility: float = math.nan
    dark_path_conformity: float = math.nan
    mean_speed: float = math.nan
    median_speed: float = math.nan
    slow_fraction: float = math.nan
    stopped_fraction: float = math.nan
    off_map_samples: int = 0  # samples farther than NEAR_MAP_M outside the map, left out
    guard_samples_off_map: int = 0  # guard samples beyond the near-map margin, taken as absent
    missing: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        """JSON-ready: NaN -> None, and ``missing`` names them."""
        out = {}
        for k, v in asdict(self).items():
            if isinstance(v, float) and not math.isfinite(v):
                out[k] = None
            else:
                out[k] = v
        out["missing"] = [
            f.name
            for f in fields(self)
            if isinstance(getattr(self, f.name), float) and not math.isfinite(getattr(self, f.name))
        ]
        return out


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
        raise ValueError(f"{what}: times must be strictly increasing")
    return t, xy


def sample_weights(t: np.ndarray) -> np.ndarray:
    """Time each sample stands for (half the gaps on either side); a lone sample weighs 1."""
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return np.ones(len(t))
    gaps = np.diff(t)
    w = np.empty(len(t))
    w[0] = gaps[0] / 2
    w[-1] = gaps[-1] / 2
    w[1:-1] = (gaps[:-1] + gaps[1:]) / 2
    return w


def _velocity(t: np.ndarray, xy: np.ndarray, lag_s: float) -> np.ndarray:
    """Velocity (N, 2) from positions lag_s/2 before and after (interpolated, clamped)."""
    if len(t) < 2:
        return np.zeros((len(t), 2))
    ta = np.clip(t - lag_s / 2, t[0], t[-1])
    tb = np.clip(t + lag_s / 2, t[0], t[-1])
    pa = np.stack([np.interp(ta, t, xy[:, 0]), np.interp(ta, t, xy[:, 1])], 1)
    pb = np.stack([np.interp(tb, t, xy[:, 0]), np.interp(tb, t, xy[:, 1])], 1)
    return (pb - pa) / np.maximum(tb - ta, 1e-9)[:, None]


def speeds(t: np.ndarray, xy: np.ndarray, lag_s: float = 0.5) -> np.ndarray:
    """Speed (N,) m/s, differenced over lag_s to keep tracking jitter out."""
    return np.hypot(*_velocity(np.asarray(t, float), np.asarray(xy, float), lag_s).T)


def headings_from_track(
    t: np.ndarray, xy: np.ndarray, smooth_s: float = 1.0, min_speed: float = 0.2
) -> np.ndarray:
    """A guard's heading (N,) radians from its smoothed velocity; held at the last moving
    heading while slower than min_speed (the first moving heading before it first moves).
    NaN throughout for a guard that never moves (facing unknown: treated as all round)."""
    t, xy = _check_track(t, xy, "guard track")
    v = _velocity(t, xy, smooth_s)
    moving = np.hypot(v[:, 0], v[:, 1]) >= min_speed
    if not moving.any():
        return np.full(len(t), np.nan)
    idx = np.where(moving, np.arange(len(t)), -1)
    idx = np.maximum.accumulate(idx)
    idx[idx < 0] = np.flatnonzero(moving)[0]
    return np.arctan2(v[idx, 1], v[idx, 0])


def _guard_at(g: GuardTrack, t: np.ndarray, params: MetricParams):
    """Guard position, heading and presence at times t."""
    gt, gxy = _check_track(g.t, g.xy, "guard track")
    if g.heading is None:
        head = headings_from_track(gt, gxy, params.heading_smooth_s, params.heading_min_speed)
    else:
        head = np.asarray(g.heading, dtype=float).reshape(-1)
        if len(head) != len(gt):
            raise ValueError(f"guard heading has {len(head)} values for {len(gt)} samples")
    tol = params.guard_time_tolerance
    present = (t >= gt[0] - tol) & (t <= gt[-1] + tol)
    pos = np.stack([np.interp(t, gt, gxy[:, 0]), np.interp(t, gt, gxy[:, 1])], 1)
    # nearest sample's heading (angles do not interpolate linearly)
    k = np.clip(np.searchsorted(gt, t), 0, len(gt) - 1)
    km = np.clip(k - 1, 0, len(gt) - 1)
    k = np.where(np.abs(gt[km] - t) < np.abs(gt[k] - t), km, k)
    return pos, head[k], present


def _wmean(x: np.ndarray, w: np.ndarray) -> float:
    total = w.sum()
    return float((x * w).sum() / total) if total > 0 else float(np.mean(x))


NEAR_MAP_M = 1.0


def clamp_near_map(grid: OccupancyGrid, xy: np.ndarray, margin_m: float = NEAR_MAP_M) -> np.ndarray:
    """Points within ``margin_m`` outside the map moved onto its edge (tracking noise at a wall
    or a doorway on the map's boundary); points farther out are left for the caller to reject."""
    x0, x1, y0, y1 = grid.extent
    eps = grid.resolution * 1e-3
    out = np.array(xy, dtype=float, copy=True)
    near_x = (out[:, 0] > x0 - margin_m) & (out[:, 0] < x1 + margin_m)
    near_y = (out[:, 1] > y0 - margin_m) & (out[:, 1] < y1 + margin_m)
    near = near_x & near_y
    out[near, 0] = np.clip(out[near, 0], x0 + eps, x1 - eps)
    out[near, 1] = np.clip(out[near, 1], y0 + eps, y1 - eps)
    return out


def track_metrics(
    grid: OccupancyGrid,
    t: np.ndarray,
    xy: np.ndarray,
    guards: Sequence[GuardTrack] = (),
    vhat: np.ndarray | None = None,
    params: MetricParams | None = None,
    conformity: bool = True,
) -> TrackMetrics:
    """All metrics of one track (module docstring); vhat is the normalised generalized map."""
    p = params or MetricParams()
    t, xy = _check_track(t, xy, "track")
    if not grid.free.any():
        raise MapError("the map has no free cells")
    xy = clamp_near_map(grid, xy)
    cells = grid.world_to_cell(xy)
    inside = grid.in_bounds(cells)
    off_map = int((~inside).sum())
    if 2 * off_map >= len(t):
        bad = xy[~inside][0]
        raise MapError(
            f"{off_map} of {len(t)} track point(s) outside the map, first "
            f"({bad[0]:.3f}, {bad[1]:.3f}) m; map extent "
            f"{tuple(round(e, 3) for e in grid.extent)} (is this the site's map?)"
        )
    if off_map:  # a few samples off the map (a projection error at the image edge): left out
        t, xy, cells = t[inside], xy[inside], cells[inside]
    in_free = grid.free[cells[:, 0], cells[:, 1]]
    cells = snap_to_free(grid, cells)
    free_xy = np.where(in_free[:, None], xy, grid.cell_to_world(cells))
    w = sample_weights(t)
    m = TrackMetrics(n_samples=len(t), duration_s=float(t[-1] - t[0]), off_map_samples=off_map)

    if guards:
        d_max = p.d_max or float(np.hypot(grid.shape[0], grid.shape[1]) * grid.resolution)
        any_present = np.zeros(len(t), dtype=bool)
        seen = np.zeros(len(t), dtype=bool)
        prox = np.zeros(len(t))
        for g in guards:
            gpos, ghead, present = _guard_at(g, t, p)
            # a guard's tracker output can stray beyond the map (a foot point behind a wall,
            # a coasting track): such samples say nothing about where the guard looks
            gpos = clamp_near_map(grid, gpos)
            near = grid.in_bounds(grid.world_to_cell(gpos))
            m.guard_samples_off_map += int(np.count_nonzero(present & ~near))
            present &= near
            if not present.any():
                continue
            gpos = gpos[present]
            gcells = grid.world_to_cell(gpos)
            gfree = grid.free[gcells[:, 0], gcells[:, 1]]
            gpos = np.where(gfree[:, None], gpos, grid.cell_to_world(snap_to_free(grid, gcells)))
            vis, pr = sentry_proximity_pairs(
                grid, gpos, ghead[present], free_xy[present], p.fov, p.max_range, d_max
            )
            any_present |= present
            seen[present] |= vis
            prox[present] = np.maximum(prox[present], pr)
        if any_present.any():
            wp = w[any_present]
            m.mean_sentry_proximity = _wmean(prox[any_present], wp)
            m.time_in_view_fraction = _wmean(seen[any_present].astype(float), wp)
            m.time_in_view_s = float(w[seen].sum())

    if vhat is not None:
        vh = np.asarray(vhat, dtype=float)
        if vh.shape != grid.shape:
            raise ValueError(f"vhat has shape {vh.shape}, the map {grid.shape}")
        m.mean_general_visibility = _wmean(vh[cells[:, 0], cells[:, 1]], w)
        if conformity and len(t) >= 2:
            start, goal = grid.cell_to_world(cells[0]), grid.cell_to_world(cells[-1])
            try:
                dark = dark_path(grid, start, goal, vh, p.alpha)
                short = dark_path(grid, start, goal, None, 0.0)
                m.dark_path_conformity = path_conformity(free_xy, dark.xy, short.xy, p.min_path_separation)
            except MapError:
                pass  # start and end in separate free regions: conformity stays missing

    if len(t) >= 2:
        sp = speeds(t, xy, p.speed_lag_s)
        m.mean_speed = _wmean(sp, w)
        m.median_speed = float(np.median(sp))
        m.slow_fraction = _wmean((sp < p.slow_speed).astype(float), w)
        m.stopped_fraction = _wmean((sp < p.stopped_speed).astype(float), w)
    m.missing = [k for k, v in m.to_dict().items() if v is None]
    return m
