"""A third behaviour family, held out (family ``social``): never used to choose the covert
score's features, weights or threshold; bench/held_out.py only reports the default prior's
ROC AUC on it, as a stranger's generator would be scored.

Everyone moves by a social-force model (Helbing & Molnár 1995), stepped every ``DT`` s:

    dv/dt = (v0·e - v) / τ + A_w·exp(-(d - r) / B_w)·∇d + A·exp((2r - |Δ|) / B)·Δ/|Δ|,

e the unit direction to the walker's next waypoint (a look-ahead point on his shortest route,
sim.actors._route), d the distance to the nearest obstacle (sim.sites.clearance) and ∇d its
gradient, Δ the offset from the other person; speed capped at 1.3·v0; a step into an obstacle
is not taken (the velocity is zeroed). Nothing here plans against a schedule (sim.covert) or
dashes along a dark route (sim.dash).

- the guard walks a closed loop through 3-5 random free points at 1.0-1.3 m/s, stopping at a
  corner now and then; he faces his direction of motion;
- an overt walker goes START -> GOAL on the shortest route and sometimes stops where he is
  (0-2 stops, 2-8 s each); he ignores the guard;
- a covert hider hops from cover to cover (free cells next to an obstacle in the darker 40 %
  of the site, each 1.5-4 m away in a straight line and 1.5 m nearer GOAL on foot, the
  darkest and nearest first) and moves
  only when the guard looks away: at cover he waits while the guard attends to him (he lies
  within the guard's ±90° and, for a bold hider, in the guard's line of sight; a cautious one
  ignores walls) and for ``react`` s after; caught in the open he freezes or hurries on to
  cover (per hider).

Scenarios: ``speed`` (the hider is slower and longer: overt at 1.0-1.4 m/s) and ``matched``
(overt walkers at the hider's desired pace, 0.4-0.75 m/s, stopping 1-3 times).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import dijkstra

from darkpath.scorer.grid import OccupancyGrid
from darkpath.scorer.visibility import line_of_sight, sentry_proximity_pairs
from darkpath.sim.actors import BODY_RADIUS, _route
from darkpath.sim.planning import _graph, general_visibility_hat, inflate, nearest_free, resample
from darkpath.sim.sites import clearance

__all__ = ["DT", "SCENARIOS", "SocialRun", "simulate_social"]

DT = 0.1
SCENARIOS = ("speed", "matched")
TAU, A_WALL, B_WALL, A_PED, B_PED = 0.5, 1.5, 0.1, 2.0, 0.3
STUCK_S = 2.0


@dataclass(frozen=True)
class SocialRun:
    """One run: the guard's and the subject's positions (N, 2) at times t (N,); NaN rows where
    absent. label covert | overt."""

    t: np.ndarray
    guard: np.ndarray
    subject: np.ndarray
    label: str


class _Floor:
    """What walkers read from the map: clearance, its gradient, the free test, V̂ quantiles."""

    def __init__(self, grid: OccupancyGrid) -> None:
        self.grid = grid
        self.clear = clearance(grid)
        gy, gx = np.gradient(self.clear, grid.resolution)
        self.grad = np.stack([gx, gy], -1)  # rows grow with y: d/dx along columns
        self.safe = inflate(grid, BODY_RADIUS)
        vh = general_visibility_hat(grid)
        ranked = np.sort(vh[np.isfinite(vh)])
        self.q = np.where(np.isfinite(vh), np.searchsorted(ranked, np.nan_to_num(vh)) / len(ranked),
                          1.0)

    def wall_force(self, xy: np.ndarray) -> np.ndarray:
        r, c = self.grid.world_to_cell(xy[None])[0]
        d = self.clear[r, c]
        return A_WALL * np.exp(-(d - BODY_RADIUS) / B_WALL) * self.grad[r, c]

    def ok(self, xy: np.ndarray) -> bool:
        cell = self.grid.world_to_cell(xy[None])
        return bool(self.grid.in_bounds(cell)[0] and self.safe.is_free_world(xy[None])[0])


class _Walker:
    def __init__(self, floor: _Floor, route: np.ndarray, v0: float) -> None:
        self.floor = floor
        self.pts = resample(route, 0.25)[0]
        self.i = 0
        self.xy = self.pts[0].copy()
        self.v = np.zeros(2)
        self.v0 = v0
        self.heading = 0.0
        self.stuck = 0.0

    def retarget(self, route: np.ndarray) -> None:
        self.pts = resample(route, 0.25)[0]
        self.i = 0

    @property
    def arrived(self) -> bool:
        return self.i >= len(self.pts) - 1 and float(np.hypot(*(self.pts[-1] - self.xy))) < 0.3

    def step(self, other: np.ndarray | None, go: bool) -> None:
        while self.i < len(self.pts) - 1 and np.hypot(*(self.pts[self.i] - self.xy)) < 0.6:
            self.i += 1
        ahead = self.pts[min(self.i + 2, len(self.pts) - 1)] - self.xy
        dist = float(np.hypot(*ahead))
        want = self.v0 * ahead / dist if go and dist > 1e-6 else np.zeros(2)
        if go and self.stuck > STUCK_S:  # pinned in a doorway: walk the route point to point
            nxt = self.pts[min(self.i + 1, len(self.pts) - 1)] - self.xy
            n = float(np.hypot(*nxt))
            step = nxt * min(1.0, self.v0 * DT / n) if n > 1e-9 else nxt
            self.xy, self.v = self.xy + step, step / DT
            self.stuck = 0.0 if n < 0.3 else self.stuck
            return
        f = (want - self.v) / TAU + min(1.0, self.v0) * self.floor.wall_force(self.xy)
        if other is not None and np.all(np.isfinite(other)):
            d = self.xy - other
            n = float(np.hypot(*d))
            if 1e-6 < n < 3.0:
                f = f + A_PED * np.exp((2 * BODY_RADIUS - n) / B_PED) * d / n
        v = self.v + DT * f
        s = float(np.hypot(*v))
        if s > 1.3 * self.v0:
            v = v * 1.3 * self.v0 / s
        if not go and s < 0.05:
            v = np.zeros(2)
        for trial in (v, v * (1, 0), v * (0, 1), np.zeros(2)):  # blocked: slide along the wall
            if not trial.any() or self.floor.ok(self.xy + DT * trial):
                self.xy, self.v = self.xy + DT * trial, trial
                break
        self.stuck = self.stuck + DT if go and np.hypot(*self.v) < 0.05 else 0.0
        if np.hypot(*self.v) > 0.2:
            self.heading = float(np.arctan2(self.v[1], self.v[0]))


def _random_free(floor: _Floor, rng: np.random.Generator, margin: float) -> np.ndarray:
    cells = np.argwhere(floor.clear > margin)
    return floor.grid.cell_to_world(cells[int(rng.integers(len(cells)))][None])[0]


def _guard_loop(floor: _Floor, rng: np.random.Generator) -> np.ndarray:
    pts = np.array([_random_free(floor, rng, 1.0) for _ in range(int(rng.integers(3, 6)))])
    c = pts.mean(axis=0)
    pts = pts[np.argsort(np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]))]
    legs = [_route(floor.grid, pts[i], pts[(i + 1) % len(pts)]) for i in range(len(pts))]
    return np.vstack(legs)


def _end_points(floor: _Floor, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    x0, x1, y0, y1 = floor.grid.extent
    diag = float(np.hypot(x1 - x0, y1 - y0))
    for _ in range(500):
        a, b = _random_free(floor, rng, 0.5), _random_free(floor, rng, 0.5)
        if np.hypot(*(a - b)) > 0.55 * diag:
            return a, b
    return a, b


def _attends(floor: _Floor, guard: _Walker, xy: np.ndarray, walls: bool) -> bool:
    d = xy - guard.xy
    off = abs(float(np.angle(np.exp(1j * (np.arctan2(d[1], d[0]) - guard.heading)))))
    if off > np.pi / 2 or float(np.hypot(*d)) > 15.0:
        return False
    if not walls:
        return True
    eye = guard.xy  # the walls' push can leave him a hair inside an obstacle cell
    rc = floor.grid.world_to_cell(eye[None])[0]
    if not floor.grid.free[rc[0], rc[1]]:
        eye = nearest_free(floor.grid, eye)
    vis, _ = sentry_proximity_pairs(floor.grid, eye[None], np.array([guard.heading]), xy[None])
    return bool(vis[0])


def _to_goal(floor: _Floor, goal: np.ndarray) -> np.ndarray:
    """Walking distance (metres) from every cell to GOAL over the body-inflated free cells
    (inf where unreachable)."""
    g, idx, cells = _graph(floor.safe)
    rc = floor.grid.world_to_cell(goal[None])[0]
    out = np.full(floor.grid.shape, np.inf)
    out[cells[:, 0], cells[:, 1]] = dijkstra(g, indices=int(idx[rc[0], rc[1]]))
    return out


def _next_cover(floor: _Floor, here: np.ndarray, goal: np.ndarray, cover: np.ndarray,
                to_goal: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The next cover point: 1.5-4 m away in a straight line, at least 1.5 m nearer GOAL on
    foot, the darkest and nearest first (with a little randomness); GOAL when none."""
    d_here = np.hypot(*(cover - here).T)
    hc = floor.grid.world_to_cell(here[None])[0]
    cc = floor.grid.world_to_cell(cover)
    gain = to_goal[hc[0], hc[1]] - to_goal[cc[:, 0], cc[:, 1]]
    ok = (d_here >= 1.5) & (d_here <= 4.0) & (gain >= 1.5)
    if ok.any():
        ok[ok] = line_of_sight(floor.safe, np.repeat(hc[None], ok.sum(), 0), cc[ok])
    if not ok.any():
        return goal
    cost = floor.q[cc[ok, 0], cc[ok, 1]] + 0.1 * d_here[ok] + rng.uniform(0, 0.15, ok.sum())
    return cover[ok][int(np.argmin(cost))]


def simulate_social(grid: OccupancyGrid, label: str, scenario: str, seed: int,
                    max_s: float = 180.0, floor: _Floor | None = None) -> SocialRun:
    """One run of the family (module docstring) on ``grid``: the guard on his loop from t = 0,
    the subject entering at 2-6 s, until the subject is at GOAL (or ``max_s``)."""
    if scenario not in SCENARIOS or label not in ("covert", "overt"):
        raise ValueError(f"scenario {scenario!r} / label {label!r} unknown")
    rng = np.random.default_rng([seed, 11, 0 if label == "covert" else 1])
    floor = floor or _Floor(grid)
    loop = _guard_loop(floor, rng)
    loop = np.roll(loop, -int(rng.integers(len(loop))), axis=0)
    guard = _Walker(floor, np.vstack([loop] * 30), rng.uniform(1.0, 1.3))
    start, goal = _end_points(floor, rng)
    start, goal = nearest_free(floor.safe, start), nearest_free(floor.safe, goal)
    t_enter = float(rng.uniform(2.0, 6.0))
    if label == "overt":
        v0 = rng.uniform(1.0, 1.4) if scenario == "speed" else rng.uniform(0.4, 0.75)
        n_stops = int(rng.integers(0, 3)) if scenario == "speed" else int(rng.integers(1, 4))
    else:
        v0 = rng.uniform(0.4, 0.75)
        n_stops = 0
    sub = _Walker(floor, _route(grid, start, goal), float(v0))
    route_len = float(np.sum(np.hypot(*np.diff(sub.pts, axis=0).T)))
    stops = sorted((float(rng.uniform(0.1, 0.9) * route_len), float(rng.uniform(2.0, 8.0)))
                   for _ in range(n_stops))
    cover = np.zeros((0, 2))
    if label == "covert":
        near = (floor.clear <= 0.9) & (floor.q < 0.4) & floor.safe.free
        cover = grid.cell_to_world(np.argwhere(near))
    walls = bool(rng.random() < 0.5)
    freeze = bool(rng.random() < 0.5)
    react = float(rng.uniform(0.5, 1.5))
    to_goal = _to_goal(floor, goal) if label == "covert" else np.zeros(grid.shape)
    target = _next_cover(floor, start, goal, cover, to_goal, rng) if label == "covert" else goal
    if label == "covert":
        sub.retarget(_route(grid, start, target))
    clear_for, walked, pause_left, guard_pause = 0.0, 0.0, 0.0, 0.0
    ts, gs, ss = [], [], []
    n = int(max_s / DT)
    corner = 0
    for k in range(n):
        t = k * DT
        # the guard: stops at a corner of his loop now and then
        if guard_pause > 0:
            guard_pause -= DT
            guard.step(None, False)
        else:
            guard.step(sub.xy if t >= t_enter else None, True)
            if guard.i // 8 != corner:
                corner = guard.i // 8
                if rng.random() < 0.08:
                    guard_pause = float(rng.uniform(2.0, 5.0))
        here = np.full(2, np.nan)
        done = sub.arrived and (label == "overt" or np.allclose(target, goal))
        if t >= t_enter and not done:
            if label == "overt":
                go = True
                if pause_left > 0:
                    pause_left -= DT
                    go = False
                elif stops and walked >= stops[0][0]:
                    pause_left = stops.pop(0)[1]
                    go = False
            else:
                watched = _attends(floor, guard, sub.xy, walls)
                clear_for = 0.0 if watched else clear_for + DT
                at_cover = float(np.hypot(*(sub.xy - target))) < 0.4
                if at_cover and not np.allclose(target, goal):
                    target = _next_cover(floor, sub.xy, goal, cover, to_goal, rng)
                    sub.retarget(_route(grid, sub.xy, target))
                if watched and (freeze or at_cover):
                    go = False
                elif np.hypot(*sub.v) > 0.1:
                    go = True
                else:
                    go = clear_for >= react
            before = sub.xy.copy()
            sub.step(guard.xy, go)
            walked += float(np.hypot(*(sub.xy - before)))
            here = sub.xy.copy()
        elif done and t > t_enter + 1:
            break
        ts.append(t)
        gs.append(guard.xy.copy())
        ss.append(here)
    return SocialRun(np.array(ts), np.array(gs), np.array(ss), label)
