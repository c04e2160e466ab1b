"""A fourth behaviour family, written blind (family ``patrol_world``): a stranger's generator,
designed from how people behave around a patrolling guard without looking at the covert
score's cues, never used to choose or fit the score; bench/held_out_family4.py only reports the
default prior's ROC AUC on it.

Everybody is a kinematic path follower stepped every ``DT`` s: a route (sim.actors._route, or a
cost-weighted 8-connected shortest path on the free cells 0.3 m from obstacles), an arc
position advanced at the current speed, the speed moved towards the wanted one by at most
``ACCEL`` m/s² (stopping at ``DECEL``). Nothing is social-force (sim.social) or a dark-route dash
(sim.dash) or a space-time plan (sim.covert).

- **Guard**: a tour of 3-6 posts (vantage points: free points 0.8 m from obstacles, those
  that see more cells all round likelier, spread out), walked at
  0.9-1.3 m/s; at a post he stands 3-10 s (p = 0.75) and looks around: his facing sweeps
  base ± 0.6-1.3 rad with a 3-7 s period, a third of the time turning right round for a
  while; walking, he faces his motion but glances 0.5-1.2 rad aside for 0.8-2 s every ~8 s;
  facing turns at most 3 rad/s. He reverses his tour at a post (p = 0.2) and on 12 % of legs
  doubles back half-way after a look behind. His true facing is stored (``guard_facing``).
- **Seen** (the label's ground truth and the hiders' belief): the subject's cell in the
  guard's line of sight (scorer.visibility.sentry_proximity_pairs) within ±90° of his facing.
  A hider sees the guard ``delay`` = 0.2-0.8 s late, believes his field of view is 135°,
  180° or 225° wide and that beyond 15-30 m he does not notice anyone. Hiders have watched
  the beat before: their *darkness* of a cell is the share of 30 points of the guard's walk
  that see it (all round). *Ducking*: of the points out of the guard's line of sight now
  and 1.5 s on (as he believes), the one in a straight line within 3 m (creeper 4 m) with
  the least distance + 4 m · darkness; else back the way he came (up to 15 m) or on along
  his path (up to 10 m) to the first such point; else the least walk (up to 12 m) +
  4 m · darkness; hurrying at max(1.3, 1.5 × pace) m/s.
  The covert enter only once the guard neither (as they believe) sees START nor is within
  4 m of it (at most 60 s after their entry time).
- **Covert** (one of three per run, in turn by seed):
  *shadower* — a wall-hugging, dark route (edge cost 1 + 3·clip((clearance - 0.35) / 0.8,
  0, 1) + 3·darkness);
  waits until the guard (as he believes) can see neither him nor the next 1.5-2.5 m of the
  route for 0.4-1.2 s, then moves at 0.5-0.85 m/s and stops where the route ahead comes into
  view; seen (moving or waiting) he ducks and waits there, unless he misjudges it
  (p = 0.1-0.25: carries on, or stays put, 1-2.5 s); with nowhere to duck he hurries on at
  1.4 × pace for 3 s; after 15-40 s of waiting (less each time) he goes anyway for 3-6 s.
  *creeper* — crouched, 0.25-0.5 m/s (±10 %), along the route darkest to the guard's beat
  (edge cost 1 + 6·darkness + 1.5·clip((clearance - 0.35) / 1.0, 0, 1)), never standing
  long: where the next 1.5 m are watched he pauses at most a quarter of his patience
  (4-10 s); watched himself, he ducks and pauses likewise, else creeps on or (half of them)
  stops 1.5-3 s; then 4 s without a new pause.
  *tailer* — lurks at START (up to 10-30 s) until the guard walks past within 6 m, then
  follows the guard's own trail 4-7 m (and at least 3 m in a straight line) behind him,
  at the guard's pace (at most 1.4 m/s); as soon as the guard stops (he will look around),
  or when watched, he ducks, and returns to the trail once the guard walks on and has not
  (he believes) seen him for 0.4-1.2 s; 20-60 s after joining the trail (hiding or
  trailing then), or once within 35 % of the
  START-GOAL distance of GOAL, he breaks off and makes for GOAL as a shadower (also when the
  guard never comes).
- **Overt** (one of four per run, in turn by seed; 40 % of them notice the guard when he is within 7 m ahead
  and slow to 50-75 % for 1.5-3 s, a third of those stopping 1-2 s to let him pass):
  *commuter* START -> GOAL; *stroller* by way of 1-3 shop fronts (free points 0.4-0.6 m from
  an obstacle, a detour of at most 1.6× the direct distance), standing 3-12 s at each;
  *waiter* to a spot 0.4-0.8 m from a wall near the middle of the way, standing 10-40 s,
  then on; *group* of 2-3 (a commuter or stroller leading, 1-2 companions ``companions``
  following his trail 0.8-1.5 s behind, side by side where the clearance allows).

Scenarios: ``speed`` (overt walk 1.0-1.5 m/s, strollers 0.6-1.0, 0-1 short stops of 1-4 s;
the covert slower overall) and ``matched`` (overt walk at 0.35-0.75 m/s with 2-5 stops of
2-10 s besides their type's). Covert behaviour is the same in both.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse.csgraph import dijkstra

from darkpath.scorer.grid import OccupancyGrid
from darkpath.scorer.visibility import line_of_sight, sentry_proximity_pairs, sentry_visibility
from darkpath.sim.actors import BODY_RADIUS, _route
from darkpath.sim.planning import (
    PlanningError,
    _graph,
    chaikin,
    inflate,
    nearest_free,
    path_is_clear,
    resample,
)
from darkpath.sim.sites import clearance

__all__ = ["COVERT", "DT", "FOV", "OVERT", "SCENARIOS", "PatrolRun", "World",
           "simulate_patrol_world"]

DT = 0.1
SCENARIOS = ("speed", "matched")
COVERT = ("shadower", "creeper", "tailer")
OVERT = ("commuter", "stroller", "waiter", "group")
FOV = np.pi  # the guard's field of view in the label's ground truth
ACCEL, DECEL, TURN = 1.2, 3.0, 3.0  # m/s², m/s², rad/s
PLAN_MARGIN = 0.3
Seen = Callable[[int, np.ndarray], bool]  # (step, points) -> does the hider believe any seen
Duck = Callable[..., bool]  # (step, keep_path, after[, radius]) -> ducking started


@dataclass(frozen=True)
class PatrolRun:
    """One run: times t (N,), the guard's position (N, 2) and true facing (N,) (rad from +x
    towards +y), the subject's position (N, 2) and any companions' (N, K, 2), NaN rows where
    absent. label covert | overt (companions are overt); kind the subject's strategy or type."""

    t: np.ndarray
    guard: np.ndarray
    guard_facing: np.ndarray
    subject: np.ndarray
    label: str
    kind: str
    companions: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 2)))


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


class World:
    """What people read from the map: clearance, the free tests, seeing, hiding, routes."""

    def __init__(self, grid: OccupancyGrid) -> None:
        self.grid = grid
        self.clear = clearance(grid)
        self.safe = inflate(grid, BODY_RADIUS)
        self.plan = inflate(grid, PLAN_MARGIN)
        self.hug = 1.0 + 3.0 * np.clip((self.clear - 0.35) / 0.8, 0.0, 1.0)
        self._vantage: tuple[np.ndarray, np.ndarray] | None = None

    def vantage(self) -> tuple[np.ndarray, np.ndarray]:
        """80 candidate posts (free points 0.8 m from obstacles, fixed per map) and the number
        of cells each sees all round: guards stand where they see much."""
        if self._vantage is None:
            pts = self.grid.cell_to_world(np.argwhere(self.clear > 0.8))
            pts = pts[np.random.default_rng(0).choice(len(pts), min(80, len(pts)), replace=False)]
            seen = np.array([sentry_visibility(self.grid, p, 0.0, 2 * np.pi).sum() for p in pts])
            self._vantage = (pts, seen)
        return self._vantage

    def free(self, xy: np.ndarray) -> bool:
        return bool(self.safe.is_free_world(np.asarray(xy)[None])[0])

    def clear_at(self, xy: np.ndarray) -> float:
        r, c = self.grid.world_to_cell(np.asarray(xy)[None])[0]
        return float(self.clear[r, c])

    def sees(self, gxy: np.ndarray, facing: float, pts: np.ndarray, fov: float = FOV,
             max_range: float | None = None) -> np.ndarray:
        """Per point (M, 2): in the guard's line of sight and within ±fov/2 of his facing."""
        pts = np.asarray(pts, float).reshape(-1, 2)
        n = len(pts)
        vis, _ = sentry_proximity_pairs(self.grid, np.repeat(np.asarray(gxy)[None], n, 0),
                                        np.full(n, facing), pts, min(fov, 2 * np.pi), max_range)
        return vis

    def hiding_spot(self, here: np.ndarray, gxy: np.ndarray, radius: float = 3.0,
                    darkness: np.ndarray | None = None) -> np.ndarray | None:
        """Among the points within ``radius`` reachable in a straight line that the guard at
        any of ``gxy`` (M, 2) cannot see whichever way he faces, the one with the least
        distance + 4 m · ``darkness`` (share of the beat seeing it; 0 if not given); None when
        there is none."""
        g = self.grid
        rc = g.world_to_cell(np.asarray(here)[None])[0]
        k = int(radius / g.resolution)
        r0, r1 = max(rc[0] - k, 0), min(rc[0] + k + 1, g.shape[0])
        c0, c1 = max(rc[1] - k, 0), min(rc[1] + k + 1, g.shape[1])
        rr, cc = np.mgrid[r0:r1, c0:c1]
        near = np.hypot(rr - rc[0], cc - rc[1]) <= k
        cand = np.stack([rr[near], cc[near]], -1)
        cand = cand[self.plan.free[cand[:, 0], cand[:, 1]]]
        if not len(cand) or not self.plan.free[rc[0], rc[1]]:
            return None
        for gc in g.world_to_cell(np.asarray(gxy).reshape(-1, 2)):
            cand = cand[~line_of_sight(g, np.repeat(gc[None], len(cand), 0), cand)]
            if not len(cand):
                return None
        cand = cand[line_of_sight(self.plan, np.repeat(rc[None], len(cand), 0), cand)]
        if not len(cand):
            return None
        cost = np.hypot(*(cand - rc).T) * g.resolution
        if darkness is not None:
            cost = cost + 4.0 * darkness[cand[:, 0], cand[:, 1]]
        best = cand[int(np.argmin(cost))]
        return g.cell_to_world(best[None])[0]

    def retreat(self, back: np.ndarray, gxy: np.ndarray) -> np.ndarray | None:
        """The polyline ``back`` (points he walked, nearest first) up to its first point that
        none of the guard positions ``gxy`` has in line of sight; None when there is none."""
        if not len(back):
            return None
        cells = self.grid.world_to_cell(back)
        hidden = np.ones(len(back), bool)
        for gc in self.grid.world_to_cell(np.asarray(gxy).reshape(-1, 2)):
            hidden &= ~line_of_sight(self.grid, np.repeat(gc[None], len(back), 0), cells)
        if not hidden.any():
            return None
        return back[: int(np.argmax(hidden)) + 1]

    def escape(self, here: np.ndarray, gxy: np.ndarray, limit: float = 12.0,
               darkness: np.ndarray | None = None) -> np.ndarray | None:
        """A walk (polyline from ``here``) of at most ``limit`` m over the free cells
        ``PLAN_MARGIN`` from obstacles to the cell out of line of sight of every guard position
        ``gxy`` with the least walk + 4 m · ``darkness``; None when there is none."""
        g, idx, cells = _graph(self.plan)
        rc = self.grid.world_to_cell(np.asarray(here)[None])[0]
        i = int(idx[rc[0], rc[1]])
        if i < 0:
            return None
        dist, pred = dijkstra(g, indices=i, limit=limit, return_predecessors=True)
        near = np.nonzero(np.isfinite(dist))[0]
        hidden = np.ones(len(near), bool)
        for gc in self.grid.world_to_cell(np.asarray(gxy).reshape(-1, 2)):
            hidden &= ~line_of_sight(self.grid, np.repeat(gc[None], len(near), 0), cells[near])
        if not hidden.any():
            return None
        cost = dist[near[hidden]]
        if darkness is not None:
            cost = cost + 4.0 * darkness[cells[near[hidden], 0], cells[near[hidden], 1]]
        chain = [int(near[hidden][int(np.argmin(cost))])]
        while chain[-1] != i:
            chain.append(int(pred[chain[-1]]))
        return self.grid.cell_to_world(cells[chain[::-1]])

    def weighted_route(self, a: np.ndarray, b: np.ndarray, cost: np.ndarray) -> np.ndarray:
        """Shortest path from a to b on the free cells ``PLAN_MARGIN`` from obstacles, an edge
        costing its length times the mean of its end cells' ``cost``; corners lightly rounded."""
        g, idx, cells = _graph(self.plan)
        coo = g.tocoo()
        c = cost[cells[:, 0], cells[:, 1]]
        w = coo.copy()
        w.data = coo.data * 0.5 * (c[coo.row] + c[coo.col])
        ends = [p if self.plan.is_free_world(np.asarray(p, float)[None])[0]
                else nearest_free(self.plan, p) for p in (a, b)]
        rc = self.grid.world_to_cell(np.array(ends, float))
        ia, ib = int(idx[rc[0, 0], rc[0, 1]]), int(idx[rc[1, 0], rc[1, 1]])
        if ia < 0 or ib < 0:
            raise PlanningError(f"{a} or {b} is not {PLAN_MARGIN} m from obstacles")
        _, pred = dijkstra(w.tocsr(), indices=ia, return_predecessors=True)
        if pred[ib] < 0 and ia != ib:
            raise PlanningError(f"no route from {a} to {b}")
        chain = [ib]
        while chain[-1] != ia:
            chain.append(int(pred[chain[-1]]))
        pts = np.vstack([np.asarray(a, float)[None], ends[0][None],
                         self.grid.cell_to_world(cells[chain[::-1]]), ends[1][None],
                         np.asarray(b, float)[None]])
        smooth = chaikin(pts, 2)
        return smooth if path_is_clear(self.safe, resample(smooth, 0.05)[0]) else pts


class _Mover:
    """Follows a polyline at a speed that changes by at most ACCEL (DECEL when slowing)."""

    def __init__(self, xy: np.ndarray) -> None:
        self.xy = np.asarray(xy, float).copy()
        self.v = 0.0
        self.path = self.xy[None].copy()
        self.arc = np.zeros(1)
        self.s = 0.0

    def follow(self, pts: np.ndarray) -> None:
        self.path, self.arc = resample(np.vstack([self.xy[None], pts]), 0.05)
        self.s = 0.0

    @property
    def remaining(self) -> float:
        return float(self.arc[-1] - self.s)

    @property
    def done(self) -> bool:
        return self.remaining < 1e-6

    def direction(self) -> np.ndarray:
        i = int(np.searchsorted(self.arc, self.s))
        j = min(i + 4, len(self.path) - 1)
        d = self.path[j] - self.path[max(min(i, j - 1), 0)]
        n = float(np.hypot(*d))
        return d / n if n > 1e-9 else np.zeros(2)

    def ahead(self, length: float, step: float = 0.25) -> np.ndarray:
        s = np.arange(self.s + step, min(self.s + length, self.arc[-1]) + 1e-9, step)
        return np.stack([np.interp(s, self.arc, self.path[:, 0]),
                         np.interp(s, self.arc, self.path[:, 1])], -1).reshape(-1, 2)

    def step(self, v_want: float) -> None:
        v_want = min(v_want, float(np.sqrt(2 * ACCEL * self.remaining)))
        dv = v_want - self.v
        self.v += float(np.clip(dv, -DECEL * DT, ACCEL * DT))
        self.s = min(self.s + self.v * DT, float(self.arc[-1]))
        self.xy = np.array([np.interp(self.s, self.arc, self.path[:, 0]),
                            np.interp(self.s, self.arc, self.path[:, 1])])


# --------------------------------------------------------------------- the guard


def _posts(world: World, rng: np.random.Generator) -> np.ndarray:
    """3-6 posts: vantage points (World.vantage, picked with weight ∝ cells seen²), spread
    out (weight also ∝ squared distance to the posts already picked), in tour order."""
    pts, seen = world.vantage()
    w = seen.astype(float) ** 2
    chosen = [pts[int(rng.choice(len(pts), p=w / w.sum()))]]
    for _ in range(int(rng.integers(3, 7)) - 1):
        d = np.min(np.linalg.norm(pts[:, None] - np.array(chosen)[None], axis=2), axis=1)
        p = w * d ** 2
        chosen.append(pts[int(rng.choice(len(pts), p=p / p.sum()))])
    out = np.array(chosen)
    c = out.mean(axis=0)
    return out[np.argsort(np.arctan2(out[:, 1] - c[1], out[:, 0] - c[0]))]


def _guard(world: World, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The guard's positions (n, 2) and facings (n,) (module docstring)."""
    posts = _posts(world, rng)
    speed = float(rng.uniform(0.9, 1.3))
    legs: dict[tuple[int, int], np.ndarray] = {}
    xy: list[np.ndarray] = []
    face: list[float] = []
    state = {"f": 0.0, "glance": 0.0, "glance_left": 0.0}

    def turn_to(target: float) -> None:
        state["f"] = _wrap(state["f"] + float(np.clip(_wrap(target - state["f"]),
                                                      -TURN * DT, TURN * DT)))

    def walk(path: np.ndarray, stop: bool) -> None:
        pts, arc = resample(path, 0.05)
        s, v, t = 0.0, 0.0, 0.0
        ph = rng.uniform(0, 2 * np.pi)
        while s < arc[-1] - 1e-6 and len(xy) < n:
            want = speed * (1 + 0.05 * np.sin(0.8 * t + ph))
            if stop:
                want = min(want, float(np.sqrt(2 * ACCEL * (arc[-1] - s))) + 0.05)
            v += float(np.clip(want - v, -DECEL * DT, ACCEL * DT))
            s = min(s + v * DT, float(arc[-1]))
            p = np.array([np.interp(s, arc, pts[:, 0]), np.interp(s, arc, pts[:, 1])])
            i = int(np.searchsorted(arc, s))
            d = pts[min(i + 3, len(pts) - 1)] - pts[max(min(i, len(pts) - 4), 0)]
            motion = float(np.arctan2(d[1], d[0])) if np.hypot(*d) > 1e-9 else state["f"]
            if state["glance_left"] > 0:
                state["glance_left"] -= DT
            elif rng.random() < DT / 8.0:
                state["glance"] = float(rng.choice([-1, 1]) * rng.uniform(0.5, 1.2))
                state["glance_left"] = float(rng.uniform(0.8, 2.0))
            turn_to(motion + (state["glance"] if state["glance_left"] > 0 else 0.0))
            xy.append(p)
            face.append(state["f"])
            t += DT

    def look_around(duration: float, behind: bool) -> None:
        base = state["f"] + float(rng.uniform(-1.0, 1.0))
        amp, period = rng.uniform(0.6, 1.3), rng.uniform(3.0, 7.0)
        ph = rng.uniform(0, 2 * np.pi)
        p = xy[-1] if xy else posts[0]
        t = 0.0
        while t < duration and len(xy) < n:
            b = base + (np.pi if behind and duration / 3 < t < 2 * duration / 3 else 0.0)
            turn_to(b + amp * np.sin(2 * np.pi * t / period + ph))
            xy.append(p.copy())
            face.append(state["f"])
            t += DT

    i = int(rng.integers(len(posts)))
    d = 1 if rng.random() < 0.5 else -1
    xy.append(posts[i].copy())
    face.append(float(rng.uniform(-np.pi, np.pi)))
    state["f"] = face[0]
    while len(xy) < n:
        j = (i + d) % len(posts)
        if (i, j) not in legs:
            legs[(i, j)] = _route(world.grid, posts[i], posts[j])
        leg = legs[(i, j)]
        if rng.random() < 0.12:  # doubles back half-way after a look behind
            part = resample(leg, 0.05)[0]
            part = part[: max(2, int(len(part) * rng.uniform(0.4, 0.7)))]
            walk(part, True)
            look_around(float(rng.uniform(2.0, 4.0)), True)
            walk(part[::-1], True)
            d = -d
            continue
        stops = rng.random() < 0.75
        walk(leg, stops)
        if stops:
            look_around(float(rng.uniform(3.0, 10.0)), bool(rng.random() < 1 / 3))
        if rng.random() < 0.2:
            d = -d
        i = j
    return np.array(xy[:n]), np.array(face[:n])


# --------------------------------------------------------------------- subjects


def _end_points(world: World, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """START and GOAL: free points 0.5 m from obstacles near the map's edge, far apart."""
    g = world.grid
    x0, x1, y0, y1 = g.extent
    diag = float(np.hypot(x1 - x0, y1 - y0))
    pts = g.cell_to_world(np.argwhere(world.clear > 0.5))
    edge = np.minimum.reduce([pts[:, 0] - x0, x1 - pts[:, 0], pts[:, 1] - y0, y1 - pts[:, 1]])
    band = pts[edge < max(1.5, 0.15 * min(x1 - x0, y1 - y0))]
    for _ in range(200):
        a, b = band[int(rng.integers(len(band)))], band[int(rng.integers(len(band)))]
        if np.hypot(*(a - b)) > 0.5 * diag:
            try:
                _route(g, a, b)
            except PlanningError:
                continue
            return a, b
    raise PlanningError("no START/GOAL pair far enough apart on this map")


def _beat_darkness(world: World, guard: np.ndarray) -> np.ndarray:
    """Share of 30 points along the guard's walk that see each cell (all round)."""
    picks = guard[np.linspace(0, len(guard) - 1, 30).astype(int)]
    acc = np.zeros(world.grid.shape)
    for p in picks:
        acc += sentry_visibility(world.grid, p, 0.0, 2 * np.pi)
    return acc / len(picks)


def _overt_legs(world: World, rng: np.random.Generator, kind: str, scenario: str,
                start: np.ndarray, goal: np.ndarray) -> list[tuple[np.ndarray, float, float]]:
    """(route, speed, pause after) legs START -> GOAL for an overt type."""
    walk = rng.uniform(1.0, 1.5) if scenario == "speed" else rng.uniform(0.35, 0.75)
    if kind == "stroller":
        walk = rng.uniform(0.6, 1.0) if scenario == "speed" else rng.uniform(0.4, 0.7)
    via: list[tuple[np.ndarray, float]] = []
    direct = float(np.hypot(*(goal - start)))
    if kind in ("stroller", "waiter"):
        band = (0.4, 0.6) if kind == "stroller" else (0.4, 0.8)
        pts = world.grid.cell_to_world(np.argwhere((world.clear >= band[0])
                                                   & (world.clear <= band[1])))
        detour = np.hypot(*(pts - start).T) + np.hypot(*(pts - goal).T)
        if kind == "waiter":
            mid = np.abs(np.hypot(*(pts - start).T) - np.hypot(*(pts - goal).T))
            pts = pts[(detour < 1.3 * direct) & (mid < 0.3 * direct)]
        else:
            pts = pts[detour < 1.6 * direct]
        n_via = int(rng.integers(1, 4)) if kind == "stroller" else 1
        if len(pts):
            chosen = pts[rng.choice(len(pts), size=min(n_via, len(pts)), replace=False)]
            chosen = chosen[np.argsort(np.hypot(*(chosen - start).T))]
            via = [(p, float(rng.uniform(3.0, 12.0) if kind == "stroller"
                             else rng.uniform(10.0, 40.0))) for p in chosen]
    stops = int(rng.integers(0, 2)) if scenario == "speed" else int(rng.integers(2, 6))
    stop_s = (1.0, 4.0) if scenario == "speed" else (2.0, 10.0)
    legs: list[tuple[np.ndarray, float, float]] = []
    here = start
    for p, pause in [*via, (goal, 0.0)]:
        legs.append((_route(world.grid, here, p), float(walk), pause))
        here = p
    for _ in range(stops):  # split a leg at a random point for an extra stop
        k = int(rng.integers(len(legs)))
        route, v, pause = legs[k]
        pts = resample(route, 0.05)[0]
        if len(pts) < 10:
            continue
        cut = int(rng.integers(3, len(pts) - 3))
        legs[k: k + 1] = [(pts[: cut + 1], v, float(rng.uniform(*stop_s))), (pts[cut:], v, pause)]
    return legs


@dataclass
class _Hider:
    """A covert subject's private state (module docstring)."""

    strategy: str
    delay: int
    fov: float
    notice: float
    react: float
    mistake: float
    patience: float
    look: float
    pace: float
    state: str = "wait"
    clear_for: float = 0.0
    waited: float = 0.0
    bold_left: float = 0.0
    misjudge_left: float = 0.0
    stop_left: float = 0.0
    rest: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    after: str = "wait"
    trail_s: float = 0.0
    tail_t: float = 0.0


def simulate_patrol_world(grid: OccupancyGrid, label: str, scenario: str, seed: int,
                          max_s: float = 300.0, world: World | None = None,
                          kind: str | None = None) -> PatrolRun:
    """One run of the family (module docstring) on ``grid``: the guard on his tour from t = 0,
    the subject entering at 2-6 s, until the subject (and companions) reach GOAL or
    ``max_s``. ``kind`` forces a strategy / overt type (else the seed's turn in COVERT /
    OVERT, so that consecutive seeds mix them evenly)."""
    if scenario not in SCENARIOS or label not in ("covert", "overt"):
        raise ValueError(f"scenario {scenario!r} / label {label!r} unknown")
    kinds = COVERT if label == "covert" else OVERT
    rng = np.random.default_rng([seed, 44, 0 if label == "covert" else 1])
    world = world or World(grid)
    n = round(max_s / DT)
    gxy, gface = _guard(world, rng, n)
    start, goal = _end_points(world, rng)
    kind = kind or kinds[seed % len(kinds)]
    if kind not in kinds:
        raise ValueError(f"kind {kind!r} unknown for label {label!r}: expected one of {kinds}")
    k_enter = int(rng.uniform(2.0, 6.0) / DT)
    subject = np.full((n, 2), np.nan)
    comps: list[np.ndarray] = []
    if label == "overt":
        end = _run_overt(world, rng, kind, scenario, start, goal, gxy, k_enter, subject, comps)
    else:
        end = _run_covert(world, rng, kind, start, goal, gxy, gface, k_enter, subject)
    comp = np.stack(comps, 1)[:end] if comps else np.zeros((end, 0, 2))
    return PatrolRun(np.arange(end) * DT, gxy[:end], gface[:end], subject[:end], label, kind,
                     comp)


def _run_overt(world: World, rng: np.random.Generator, kind: str, scenario: str,
               start: np.ndarray, goal: np.ndarray, gxy: np.ndarray, k_enter: int,
               subject: np.ndarray, comps: list[np.ndarray]) -> int:
    """Overt subject (and companions) into ``subject`` / ``comps``; returns the run's end step."""
    n = len(gxy)
    lead_kind = str(rng.choice(["commuter", "stroller"])) if kind == "group" else kind
    legs = _overt_legs(world, rng, lead_kind, scenario, start, goal)
    aware = rng.random() < 0.4
    n_comp = int(rng.integers(1, 3)) if kind == "group" else 0
    lags = [int(rng.uniform(0.8, 1.5) / DT) for _ in range(n_comp)]
    comps.extend(np.full((n, 2), np.nan) for _ in range(n_comp))
    heading = np.zeros((n, 2))
    me = _Mover(start)
    me.follow(legs[0][0])
    leg, pause, slow_left, slow, cool = 0, 0.0, 0.0, 1.0, 0.0
    done_at: int | None = None
    for k in range(k_enter, n):
        if pause > 0:
            pause -= DT
            me.step(0.0)
        elif me.done and leg < len(legs) - 1:
            pause = legs[leg][2]
            leg += 1
            me.follow(legs[leg][0])
            me.step(0.0)
        else:
            cool -= DT
            to_g = gxy[k] - me.xy
            dist = float(np.hypot(*to_g))
            if aware and cool <= 0 and 0 < dist < 7.0 and float(me.direction() @ to_g) > 0.5 * dist:
                stop = rng.random() < 1 / 3  # lets him pass
                slow = 0.0 if stop else float(rng.uniform(0.5, 0.75))
                slow_left = float(rng.uniform(1.0, 2.0) if stop else rng.uniform(1.5, 3.0))
                cool = 12.0
            slow_left -= DT
            me.step(legs[leg][1] * (slow if slow_left > 0 else 1.0))
        subject[k] = me.xy
        d = me.direction()
        heading[k] = d if d.any() or k == k_enter else heading[k - 1]
        for c in range(n_comp):
            _companion_step(world, comps[c], subject, heading, k, k_enter, lags[c], (-1.0) ** c)
        if me.done and leg == len(legs) - 1:
            done_at = k if done_at is None else done_at
            if all(np.hypot(*(cp[k] - goal)) < 0.6 for cp in comps) or k - done_at > 3.0 / DT:
                return k + 1
    return n


def _companion_step(world: World, comp: np.ndarray, lead: np.ndarray, heading: np.ndarray,
                    k: int, k_enter: int, lag: int, side: float) -> None:
    """A companion walks the leader's trail ``lag`` steps behind, beside it where it can."""
    j = max(k - lag, k_enter)
    base = lead[j]
    h = heading[j]
    off = side * min(0.45, max(0.0, world.clear_at(base) - 0.32))
    target = base + np.array([-h[1], h[0]]) * off
    if k == k_enter:
        comp[k] = target if world.free(target) else base
        return
    old = comp[k - 1]
    for aim in (target, base):
        step = aim - old
        m = float(np.hypot(*step))
        if m > 2.2 * DT:
            step = step * 2.2 * DT / m
        if world.free(old + step):
            comp[k] = old + step
            return
    comp[k] = old


def _run_covert(world: World, rng: np.random.Generator, strategy: str, start: np.ndarray,
                goal: np.ndarray, gxy: np.ndarray, gface: np.ndarray, k_enter: int,
                subject: np.ndarray) -> int:
    """Covert subject into ``subject``; returns the run's end step."""
    n = len(gxy)
    h = _Hider(strategy, delay=int(rng.uniform(0.2, 0.8) / DT),
               fov=float(rng.choice([0.75, 1.0, 1.25]) * np.pi),
               notice=float(rng.uniform(15.0, 30.0)), react=float(rng.uniform(0.4, 1.2)),
               mistake=float(rng.uniform(0.1, 0.25)), patience=float(rng.uniform(15.0, 40.0)),
               look=float(rng.uniform(1.5, 2.5)),
               pace=float({"shadower": rng.uniform(0.5, 0.85), "creeper": rng.uniform(0.25, 0.5),
                           "tailer": rng.uniform(0.5, 0.9)}[strategy]))
    stopper = rng.random() < 0.5
    phase = rng.uniform(0, 2 * np.pi)
    g_arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(gxy, axis=0).T))])
    d_tail = float(rng.uniform(4.0, 7.0))
    lurk_max, tail_max = float(rng.uniform(10.0, 30.0)), float(rng.uniform(20.0, 60.0))
    direct = float(np.hypot(*(goal - start)))
    me = _Mover(start)
    dark = _beat_darkness(world, gxy)  # he has watched the guard's beat before
    shadow_cost = world.hug + 3.0 * dark
    if strategy == "creeper":
        me.follow(world.weighted_route(start, goal, 1.0 + 6.0 * dark + 1.5 * np.clip(
            (world.clear - 0.35) / 1.0, 0.0, 1.0)))
    elif strategy == "shadower":
        me.follow(world.weighted_route(start, goal, shadow_cost))
    else:
        h.state = "lurk"

    def believes_seen(k: int, pts: np.ndarray) -> bool:
        if not len(pts):
            return False
        j = max(k - h.delay, 0)
        return bool(world.sees(gxy[j], float(gface[j]), pts, h.fov, h.notice).any())

    def to_shadow() -> None:
        h.strategy, h.state, h.clear_for, h.waited = "shadower", "wait", 0.0, 0.0
        me.follow(world.weighted_route(me.xy, goal, shadow_cost))

    def behind(k: int) -> np.ndarray:
        """The last 15 m he came along, nearest first (the guard's trail when trailing)."""
        if h.state == "trail":
            sel = (g_arc[:k] <= h.trail_s) & (g_arc[:k] >= h.trail_s - 15.0)
            return gxy[:k][sel][::-1][::2]
        i = int(np.searchsorted(me.arc, me.s))
        back = me.path[:i][::-1]
        return back[(me.s - me.arc[:i][::-1]) <= 15.0][::5]

    def duck(k: int, keep_path: bool, after: str, radius: float = 3.0) -> bool:
        """Make for the best spot out of the guard's sight within ``radius`` (else back the
        way he came or on along his path, whichever reaches cover sooner, else the shortest
        walk to cover), then ``after``; back to here (and on along the current path when
        ``keep_path``) when leaving it (from cover ahead: on along the path)."""
        j = max(k - h.delay, 0)
        ahead = gxy[j] + (gxy[j] - gxy[max(j - 10, 0)]) * 1.5  # where he will be in 1.5 s
        guards = np.stack([gxy[j], ahead if world.free(ahead) else gxy[j]])
        spot = world.hiding_spot(me.xy, guards, radius, dark)
        rest = me.path[int(np.searchsorted(me.arc, me.s)):] if keep_path else np.zeros((0, 2))
        way = spot[None] if spot is not None else world.retreat(behind(k), guards)
        if spot is None and keep_path:  # on along his path to cover, if that is nearer
            fwd = world.retreat(me.ahead(10.0), guards)
            if fwd is not None and (way is None or len(fwd) <= len(way)):  # both 0.25 m apart
                h.rest = me.path[int(np.searchsorted(me.arc, me.s + 0.25 * len(fwd))):]
                h.state, h.after = "duck", after
                me.follow(fwd)
                return True
        if way is None:
            way = world.escape(me.xy, guards, 12.0, dark)
        if way is None:
            return False
        h.rest = np.vstack([way[::-1][1:], me.xy[None], rest])
        h.state, h.after = "duck", after
        me.follow(way)
        return True

    k_out = k_enter  # peeking in from outside until the guard neither watches START nor is near
    while k_out < min(n - 1, k_enter + int(60.0 / DT)) and (
            believes_seen(k_out, start[None]) or np.hypot(*(gxy[k_out] - start)) < 4.0):
        k_out += 1
    for k in range(k_out, n):
        t_in = (k - k_out) * DT
        if h.strategy == "tailer" and h.state != "lurk":
            h.tail_t += DT
        if h.state == "duck":  # hurrying
            me.step(max(1.3, 1.5 * h.pace))
            if me.done:
                if h.after != "lurk":
                    me.follow(h.rest)
                h.state, h.clear_for, h.waited = h.after, 0.0, 0.0
        elif h.strategy == "creeper":
            _creep_step(h, me, rng, k, believes_seen, duck, stopper,
                        1 + 0.1 * np.sin(0.5 * t_in + phase))
        elif h.strategy == "shadower":
            _shadow_step(h, me, rng, k, believes_seen, duck)
        elif h.state == "lurk":
            me.step(0.0)
            moving = g_arc[k] > g_arc[k - 1]
            if t_in > lurk_max:
                to_shadow()
            elif believes_seen(k, me.xy[None]) and duck(k, False, "lurk"):
                pass
            elif (np.hypot(*(gxy[k] - me.xy)) < 6.0 and moving
                  and not believes_seen(k, me.xy[None])):
                w0 = max(k - int(8.0 / DT), 0)
                j = w0 + int(np.argmin(np.hypot(*(gxy[w0: k + 1] - me.xy).T)))
                h.trail_s = float(g_arc[j])
                me.follow(_route(world.grid, me.xy, gxy[j]))
                h.state = "join"
        elif h.state == "hide":
            me.step(0.0)
            seen = believes_seen(k, me.xy[None])
            if seen:
                duck(k, True, "hide")
            h.clear_for = 0.0 if seen or g_arc[k] - g_arc[max(k - 5, 0)] < 0.05 \
                else h.clear_for + DT
            if h.tail_t > tail_max and h.state == "hide":
                to_shadow()
            elif h.clear_for >= h.react and h.state == "hide":
                h.state = "join"
        elif believes_seen(k, me.xy[None]) and not duck(k, h.state == "join", "hide"):
            me.step(0.0)
        elif h.state == "join":
            me.step(h.pace * 1.2)
            h.state = "trail" if me.done else "join"
        elif h.state == "trail" and g_arc[k] - g_arc[max(k - 5, 0)] < 0.05 and duck(
                k, False, "hide"):  # a guard who stops will look around
            me.step(0.0)
        elif h.state == "trail":
            want = g_arc[k] - d_tail
            far = float(np.hypot(*(gxy[k] - me.xy))) > 3.0
            guard_v = (g_arc[k] - g_arc[max(k - 10, 0)]) / 1.0
            v = min(1.4, max(h.pace, 1.1 * guard_v)) if h.trail_s < want and far else 0.0
            me.v += float(np.clip(v - me.v, -DECEL * DT, ACCEL * DT))
            h.trail_s = min(h.trail_s + me.v * DT, max(want, h.trail_s))
            me.xy = np.array([np.interp(h.trail_s, g_arc, gxy[:, 0]),
                              np.interp(h.trail_s, g_arc, gxy[:, 1])])
            if h.tail_t > tail_max or np.hypot(*(me.xy - goal)) < 0.35 * direct:
                to_shadow()
        subject[k] = me.xy
        if (h.strategy != "tailer" and h.state in ("wait", "move", "creep") and me.done
                and np.hypot(*(me.xy - goal)) < 1e-6):
            return min(k + 1 + int(1.0 / DT), n)
    return n


def _shadow_step(h: _Hider, me: _Mover, rng: np.random.Generator, k: int, believes_seen: Seen,
                 duck: Duck) -> None:
    """The shadower: waits while he or the way ahead is (he believes) in the guard's sight,
    moves while it is not, ducks or freezes when seen (module docstring)."""
    if h.state == "wait":
        me.step(0.0)
        h.waited += DT
        if h.misjudge_left > 0:
            h.misjudge_left -= DT
        elif believes_seen(k, me.xy[None]):
            if rng.random() < h.mistake:  # stays put, hoping not to be noticed
                h.misjudge_left = float(rng.uniform(1.0, 2.5))
            elif duck(k, True, "wait"):
                return
            else:  # caught in the open: hurries on
                h.state, h.bold_left, h.waited = "move", 3.0, 0.0
                return
        h.clear_for = 0.0 if believes_seen(k, np.vstack([me.xy[None], me.ahead(h.look)])) \
            else h.clear_for + DT
        if h.clear_for >= h.react or h.waited >= h.patience:
            if h.waited >= h.patience:
                h.bold_left = float(rng.uniform(3.0, 6.0))
                h.patience *= 0.8
            h.state, h.waited = "move", 0.0
        return
    me.step(h.pace * (1.4 if h.bold_left > 0 else 1.0))
    h.bold_left -= DT
    if h.misjudge_left > 0:
        h.misjudge_left -= DT
    elif believes_seen(k, me.xy[None]):
        if rng.random() < h.mistake:
            h.misjudge_left = float(rng.uniform(1.0, 2.5))
        elif not duck(k, True, "wait"):
            h.bold_left = 3.0
    elif h.bold_left <= 0 and believes_seen(k, me.ahead(h.look)[2:]):
        h.state, h.clear_for = "wait", 0.0


def _creep_step(h: _Hider, me: _Mover, rng: np.random.Generator, k: int, believes_seen: Seen,
                duck: Duck, stopper: bool, wobble: float) -> None:
    """The creeper: creeps on at his pace, pausing (at most a quarter of the shadower's
    patience) where the next 1.5 m are in sight; watched, he crawls to cover within 4 m (or
    back the way he came) and waits there likewise, else creeps on (or stops 1.5-3 s)."""
    h.bold_left -= DT  # no new stop or crawl to cover while > 0
    if h.state == "wait":  # at cover
        me.step(0.0)
        h.waited += DT
        if not believes_seen(k, me.ahead(1.5)) or h.waited > h.patience / 4:
            h.state, h.bold_left = "creep", 4.0
        return
    watched = believes_seen(k, me.xy[None])
    if not watched and h.bold_left <= 0 and believes_seen(k, me.ahead(1.5)):
        h.state, h.waited = "wait", 0.0
        me.step(0.0)
        return
    if watched and h.bold_left <= 0 and duck(k, True, "wait", 4.0):
        return
    if watched and stopper and h.stop_left <= 0 and h.bold_left <= 0:
        h.stop_left = float(rng.uniform(1.5, 3.0))
    if h.stop_left > 0:
        h.stop_left -= DT
        h.bold_left = 4.0
        me.step(0.0)
        return
    me.step(h.pace * wobble)
