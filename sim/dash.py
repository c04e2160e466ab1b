"""The second behaviour family (family ``dash``): a covert intruder who waits behind cover for
the guard to look away and then dashes upright to the next cover, and overt strollers who
wander at any pace and stop to look at things. Independent of the first family (sim.covert's
time-expanded planner and sim.actors' steady walkers): no schedule is planned, nothing is
crouched, and the two labels' speeds overlap (covert dashes at 0.8-1.5 m/s and stands for
long, overt strollers walk at 0.5-1.4 m/s and stand for a while too).

Covert rule, per frame: at a cover point the intruder waits until the guard (facing his
direction of motion, ±90°) has for ``react_s`` neither looked towards him or the next leg
(walls ignored: the hider watches where the guard looks) nor seen any of the leg,
then dashes the leg; he never waits longer than ``max_wait_s``. Half the hiders, caught in
the open by the guard's turn (inside his ±90°, walls ignored), freeze where they are until
he looks away (at most 8 s per leg); the others run on. Cover points lie along the
darkest route (scorer.dark_path, α = 6, on the grid inflated by the body radius) wherever it
passes within ``cover_m`` of an obstacle in the darker 40 % of the site, at least
``min_leg_m`` apart.
"""

from __future__ import annotations

import numpy as np

from darkpath.scorer.dark_path import dark_path
from darkpath.scorer.grid import MapError, OccupancyGrid
from darkpath.scorer.visibility import sentry_proximity_pairs
from darkpath.sim.actors import (
    BODY_RADIUS,
    Actor,
    Track,
    _along,
    _fill_motion,
    _route,
    _walk_profile,
    _wander,
    person_appearance,
)
from darkpath.sim.planning import general_visibility_hat, inflate, nearest_free, resample
from darkpath.sim.sites import clearance

__all__ = ["dash_intruder", "stroller"]


def _faces(guard: Actor, k: int, pts: np.ndarray, fov: float = np.pi) -> bool:
    """Whether any of pts lies inside the guard's field of view at frame k, walls ignored
    (where he looks, as a hider watching him judges it)."""
    tr = guard.track
    if not tr.present[k]:
        return False
    d = pts - np.array([tr.x[k], tr.y[k]])
    off = np.abs(np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - tr.heading[k]))))
    return bool((off <= fov / 2).any())


def _sees(grid: OccupancyGrid, guard: Actor, k: int, pts: np.ndarray) -> bool:
    """Whether the guard sees any of pts at frame k (the sentry-visibility rule: ±90° about
    his heading, line of sight)."""
    tr = guard.track
    if not tr.present[k]:
        return False
    g = np.array([[tr.x[k], tr.y[k]]])
    if not grid.is_free_world(g)[0]:
        return True  # in a doorway cell: assume he sees
    n = len(pts)
    vis, _ = sentry_proximity_pairs(grid, np.repeat(g, n, 0), np.full(n, tr.heading[k]), pts)
    return bool(vis.any())


def _cover_points(grid: OccupancyGrid, route: np.ndarray, cover_m: float, min_leg_m: float
                  ) -> np.ndarray:
    """Indices into route (points every 0.05 m) of the cover points (within cover_m of an
    obstacle, among the darker 40 % of the site by V̂), last index included."""
    clear = clearance(grid)
    vh = general_visibility_hat(grid)
    ranked = np.sort(vh[np.isfinite(vh)])
    rc = grid.world_to_cell(route)
    q = np.searchsorted(ranked, np.nan_to_num(vh[rc[:, 0], rc[:, 1]], nan=1.0)) / len(ranked)
    near = (clear[rc[:, 0], rc[:, 1]] <= cover_m) & (q < 0.4)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route, axis=0).T))])
    stops = []
    last = 0.0
    for i in np.flatnonzero(near):
        if arc[i] - last >= min_leg_m and arc[-1] - arc[i] >= 0.5 * min_leg_m:
            stops.append(i)
            last = arc[i]
    return np.array([*stops, len(route) - 1], dtype=int)


def dash_intruder(actor_id: int, seed: int, grid: OccupancyGrid, n_frames: int, fps: float,
                  start: np.ndarray, goal: np.ndarray, t_enter: float, guard: Actor) -> Actor:
    """START -> GOAL from cover to cover, dashing while the guard looks away (module
    docstring). info: t_done, waits (seconds per cover point), dash_speed."""
    rng = np.random.default_rng(seed)
    speed = float(rng.uniform(0.8, 1.5))
    react_s = float(rng.uniform(0.3, 0.9))
    max_wait_s = float(rng.uniform(20.0, 40.0))
    max_freeze_s = 8.0
    cover_m = float(rng.uniform(0.7, 1.0))
    min_leg_m = float(rng.uniform(1.5, 3.0))
    freezes = bool(rng.random() < 0.5)
    safe = inflate(grid, BODY_RADIUS + 0.1)
    a, b = (nearest_free(safe, p) for p in (start, goal))
    try:
        vh = np.where(safe.free, np.nan_to_num(general_visibility_hat(grid)), np.nan)
        cells = dark_path(safe, a, b, vh, 6.0).xy
    except MapError:
        cells = _route(grid, a, b)
    route, _ = resample(np.vstack([start, cells, goal]), 0.05)
    stops = _cover_points(grid, route, cover_m, min_leg_m)
    pos: list[np.ndarray] = []
    k = round(t_enter * fps)
    here = 0
    waits = []
    for nxt in stops:
        leg = route[here: nxt + 1]
        # wait at cover: until the guard has looked away from him and the leg for react_s
        waited, clear_for = 0.0, 0.0
        look = leg[:: max(1, len(leg) // 6)]
        while k < n_frames and waited < max_wait_s and here > 0:
            watched = _faces(guard, k, np.vstack([route[here], look])) or _sees(grid, guard, k, look)
            clear_for = 0.0 if watched else clear_for + 1 / fps
            if clear_for >= react_s:
                break
            pos.append(route[here])
            waited += 1 / fps
            k += 1
        waits.append(waited)
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(leg, axis=0).T))])
        if not freezes:
            s = np.arange(0.0, arc[-1], speed / fps)
            pos.extend(_along(leg, s))
            k += len(s)
        else:  # caught in the open by the guard's turn: stands still until he looks away
            at, frozen = 0.0, 0.0
            while at < arc[-1] and k < n_frames:
                p = np.array([np.interp(at, arc, leg[:, 0]), np.interp(at, arc, leg[:, 1])])
                if frozen < max_freeze_s and _faces(guard, k, p[None]):
                    frozen += 1 / fps
                else:
                    at += speed / fps
                pos.append(p)
                k += 1
        here = nxt
    pos.append(route[-1])
    xy = np.array(pos)
    tr = Track.empty(n_frames)
    k0 = round(t_enter * fps)
    _fill_motion(tr, k0, xy, fps, np.zeros(len(xy), bool))
    return Actor(actor_id, "intruder", seed, person_appearance(rng), tr,
                 float(rng.uniform(0.82, 0.9)),
                 {"t_done": t_enter + len(xy) / fps, "waits": waits, "dash_speed": speed})


def stroller(actor_id: int, seed: int, grid: OccupancyGrid, n_frames: int, fps: float,
             start: np.ndarray, goal: np.ndarray, t_enter: float, role: str = "intruder"
             ) -> Actor:
    """START -> GOAL by way of 1-3 things to look at (free points anywhere, next to an
    obstacle or in the open), standing at each for 2-10 s; walks at 0.5-1.4 m/s, with a
    small lateral wander and a pace that drifts by up to ±15 %."""
    rng = np.random.default_rng(seed)
    safe = inflate(grid, BODY_RADIUS + 0.2)
    free = safe.cell_to_world(np.argwhere(safe.free))
    sights = [free[int(rng.integers(len(free)))] for _ in range(int(rng.integers(1, 4)))]
    # visit the sights in the order they lie along START -> GOAL
    direction = np.asarray(goal, float) - np.asarray(start, float)
    sights.sort(key=lambda p: float(np.dot(p - start, direction)))
    v0 = float(rng.uniform(0.5, 1.4))
    pos: list[np.ndarray] = []
    points = [np.asarray(start, float), *sights, np.asarray(goal, float)]
    for i in range(len(points) - 1):
        path = _wander(_route(grid, points[i], points[i + 1]), grid, rng,
                       float(rng.uniform(0.03, 0.1)))
        pts, arc = resample(path, 0.02)
        pauses = ([(max(float(arc[-1]) - 0.05, 0.0), float(rng.uniform(2.0, 10.0)))]
                  if i < len(points) - 2 else [])
        s = _walk_profile(float(arc[-1]), v0, fps, rng, pauses, wobble=0.15)
        pos.extend(_along(pts, s))
    xy = np.array(pos)
    tr = Track.empty(n_frames)
    _fill_motion(tr, round(t_enter * fps), xy, fps, np.zeros(len(xy), bool))
    return Actor(actor_id, role, seed, person_appearance(rng), tr, float(rng.uniform(0.82, 0.9)),
                 {"speed": v0, "sights": len(sights), "t_done": t_enter + len(xy) / fps})
