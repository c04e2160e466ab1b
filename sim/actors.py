"""Actors: guards, intruders, walkers and a robot, each a trajectory sampled at the frame rate.

Every actor has an id, a role (guard | intruder | walker | robot), a seed and an appearance;
everything about it is drawn from ``np.random.default_rng(seed)``. A trajectory never enters a
cell closer than ``BODY_RADIUS`` to an obstacle (routes are planned on an inflated grid).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import cv2
import numpy as np

from darkpath.scorer.grid import OccupancyGrid
from darkpath.sim.body import Appearance
from darkpath.sim.planning import (
    chaikin,
    inflate,
    main_region,
    nearest_free,
    path_is_clear,
    resample,
    shortest_path,
    string_pull,
)

__all__ = [
    "Actor",
    "Beat",
    "Track",
    "beat_from_loop",
    "companion",
    "guard_actor",
    "lingerer",
    "make_beat",
    "overt_intruder",
    "person_appearance",
    "robot_actor",
    "stander",
    "standing_guard",
    "walker",
]

BODY_RADIUS = 0.25  # nobody's centre comes closer than this to an obstacle
ROUTE_CLEARANCE = 0.4  # routes are planned this far from obstacles

SHIRTS = [(150, 80, 40), (60, 100, 50), (120, 120, 120), (35, 35, 38), (215, 215, 210),
          (130, 60, 100), (90, 40, 20), (120, 120, 40), (110, 150, 160), (80, 80, 70)]
TROUSERS = [(90, 60, 40), (35, 35, 35), (90, 90, 90), (120, 150, 165), (60, 50, 45)]
SKINS = [(150, 180, 225), (115, 140, 185), (80, 105, 140), (60, 75, 100)]
HAIR = [(25, 25, 30), (35, 45, 65), (110, 150, 180), (60, 60, 64)]
GUARD_VEST = (0, 110, 255)  # saturated orange, inside sites.GUARD_HSV_LOWER..UPPER


@dataclass
class Track:
    """Per-frame state; arrays of length n_frames."""

    present: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    crouched: np.ndarray
    gait: np.ndarray
    stride: np.ndarray

    @classmethod
    def empty(cls, n: int) -> Track:
        z = np.zeros(n)
        return cls(np.zeros(n, bool), z.copy(), z.copy(), z.copy(), np.zeros(n, bool),
                   z.copy(), z.copy())


@dataclass
class Actor:
    id: int
    role: str
    seed: int
    appearance: Appearance
    track: Track
    shadow: float = 0.88
    info: dict = field(default_factory=dict)

    def posture(self, k: int) -> str:
        return "crouched" if self.track.crouched[k] else "upright"


def person_appearance(rng: np.random.Generator, guard: bool = False) -> Appearance:
    skin = SKINS[int(rng.integers(len(SKINS)))]
    hair = HAIR[int(rng.integers(len(HAIR)))]
    h = float(rng.uniform(0.95, 1.07))
    if guard:
        return Appearance(GUARD_VEST, (60, 40, 30), (55, 45, 40), skin, hair, h)
    shirt = SHIRTS[int(rng.integers(len(SHIRTS)))]
    sleeves = shirt if rng.random() < 0.7 else SHIRTS[int(rng.integers(len(SHIRTS)))]
    return Appearance(shirt, TROUSERS[int(rng.integers(len(TROUSERS)))], sleeves, skin, hair, h)


# --------------------------------------------------------------------- motion along a path


def _fill_motion(track: Track, k0: int, pos: np.ndarray, fps: float, crouched: np.ndarray,
                 start_heading: float | None = None) -> None:
    """Write positions (K, 2) from frame k0 on, deriving heading (direction of motion, held
    while still), gait phase and stride from the motion."""
    n = len(track.x)
    k1 = min(n, k0 + len(pos))
    if k1 <= k0:
        return
    pos = pos[: k1 - k0]
    v = np.gradient(pos, axis=0) * fps if len(pos) > 1 else np.zeros_like(pos)
    speed = np.hypot(v[:, 0], v[:, 1])
    head = np.empty(len(pos))
    last = start_heading if start_heading is not None else (
        float(np.arctan2(*(pos[-1] - pos[0])[::-1])) if len(pos) > 1 else 0.0)
    for i in range(len(pos)):
        if speed[i] > 0.08:
            last = float(np.arctan2(v[i, 1], v[i, 0]))
        head[i] = last
    step = np.concatenate([[0.0], np.hypot(*np.diff(pos, axis=0).T)]) if len(pos) > 1 else [0.0]
    cr = crouched[: len(pos)]
    cycle = np.where(cr, 0.8, 1.35)
    gait = np.cumsum(2 * np.pi * np.asarray(step) / cycle)
    stride = np.where(cr, 0.12, 0.24) * np.clip(speed / 1.1, 0, 1)
    sl = slice(k0, k1)
    track.present[sl] = True
    track.x[sl], track.y[sl] = pos[:, 0], pos[:, 1]
    track.heading[sl] = head
    track.crouched[sl] = cr
    track.gait[sl] = gait
    track.stride[sl] = stride


def _route(grid: OccupancyGrid, a: np.ndarray, b: np.ndarray, clearance: float = ROUTE_CLEARANCE
           ) -> np.ndarray:
    """Natural route: shortest path on the inflated grid, string-pulled, corners rounded."""
    g = inflate(grid, clearance)
    a = nearest_free(g, a) if not g.is_free_world(np.asarray(a))[()] else np.asarray(a, float)
    b = nearest_free(g, b) if not g.is_free_world(np.asarray(b))[()] else np.asarray(b, float)
    raw = shortest_path(g, a, b)
    pulled = string_pull(g, raw)
    smooth = chaikin(pulled, 3)
    safe = inflate(grid, BODY_RADIUS)
    return smooth if path_is_clear(safe, resample(smooth, 0.05)[0]) else pulled


def _walk_profile(length: float, v0: float, fps: float, rng: np.random.Generator,
                  pauses: list[tuple[float, float]], wobble: float = 0.06) -> np.ndarray:
    """Arc length per frame for walking ``length`` m at about v0 with pauses (arc position,
    seconds). Speed varies slowly by +-wobble."""
    s = [0.0]
    t = 0.0
    ph = rng.uniform(0, 2 * np.pi)
    period = rng.uniform(6, 12)
    todo = sorted(pauses)
    while s[-1] < length:
        if todo and s[-1] >= todo[0][0]:
            s += [s[-1]] * int(todo[0][1] * fps)
            todo.pop(0)
            continue
        v = v0 * (1 + wobble * np.sin(2 * np.pi * t / period + ph))
        s.append(min(length, s[-1] + v / fps))
        t += 1 / fps
    return np.asarray(s)


def _along(path: np.ndarray, s: np.ndarray, closed: bool = False) -> np.ndarray:
    pts, arc = resample(path, 0.02, closed)
    if closed:
        pts = np.concatenate([pts, pts[:1]])
        total = arc[-1] + np.linalg.norm(pts[-1] - pts[-2])
        arc = np.append(arc, total)
        s = np.mod(s, total)
    return np.stack([np.interp(s, arc, pts[:, 0]), np.interp(s, arc, pts[:, 1])], -1)


def _wander(path: np.ndarray, grid: OccupancyGrid, rng: np.random.Generator, amp: float
            ) -> np.ndarray:
    """Small lateral wander (a slow sine across the route), only where the clearance allows."""
    pts, arc = resample(path, 0.05)
    if len(pts) < 3:
        return pts
    tang = np.gradient(pts, axis=0)
    tang /= np.maximum(np.linalg.norm(tang, axis=1, keepdims=True), 1e-9)
    normal = np.stack([-tang[:, 1], tang[:, 0]], -1)
    lam = rng.uniform(3.0, 6.0)
    off = amp * np.sin(2 * np.pi * arc / lam + rng.uniform(0, 2 * np.pi))
    off *= np.clip(np.minimum(arc, arc[-1] - arc) / 1.0, 0, 1)  # none at the ends
    moved = pts + normal * off[:, None]
    safe = inflate(grid, BODY_RADIUS + 0.05)
    ok = safe.is_free_world(moved)
    moved[~ok] = pts[~ok]
    return moved


# --------------------------------------------------------------------- guards


@dataclass
class Beat:
    """A guard's closed patrol loop: points every 0.02 m, arc length, speed."""

    points: np.ndarray
    arc: np.ndarray
    length: float
    speed: float

    def at(self, s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position (N, 2) and heading (N,) at arc length(s) s (wrapped); the heading is the
        direction of motion there (the tangent, as the guard's track heading)."""
        wrapped = np.mod(np.atleast_1d(np.asarray(s, float)), self.length)
        pts = np.concatenate([self.points, self.points[:1]])
        arc = np.append(self.arc, self.length)

        def xy_at(q: np.ndarray) -> np.ndarray:
            q = np.mod(q, self.length)
            return np.stack([np.interp(q, arc, pts[:, 0]), np.interp(q, arc, pts[:, 1])], -1)

        d = xy_at(wrapped + 0.06) - xy_at(wrapped - 0.06)
        return xy_at(wrapped), np.arctan2(d[:, 1], d[:, 0])


def _doubles_back(loop: np.ndarray, step: float = 0.25, max_turn: float = 2.0) -> bool:
    """Whether a closed loop turns back on itself somewhere (a turn sharper than ``max_turn``
    radians between consecutive ``step``-metre chords): a beat into a dead end and out."""
    pts, _ = resample(loop, step, closed=True)
    d = np.diff(np.concatenate([pts, pts[:1]]), axis=0)
    ang = np.arctan2(d[:, 1], d[:, 0])
    turn = np.angle(np.exp(1j * (np.roll(ang, -1) - ang)))
    return bool((np.abs(turn) > max_turn).any())


def make_beat(grid: OccupancyGrid, rng: np.random.Generator, speed: float,
              n_waypoints: int | None = None, extent: tuple | None = None) -> Beat:
    """A closed beat through 4-6 waypoints spread around the site centre (by angle, at 40-80 %
    of the half-extents, snapped into the main region), joined by natural routes, walked either
    way round. The loop must
    enclose the site centre and span at least half the site each way, so the beat crosses the
    open floor rather than hugging one wall (up to 30 draws; the last one otherwise)."""
    x0, x1, y0, y1 = extent or grid.extent
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    g = inflate(grid, ROUTE_CLEARANCE + 0.15)
    safe = inflate(grid, BODY_RADIUS)
    reach = main_region(inflate(grid, ROUTE_CLEARANCE))
    for _ in range(30):
        k = n_waypoints or int(rng.integers(4, 7))
        base = rng.uniform(0, 2 * np.pi)
        wps = []
        for i in range(k):
            ang = base + 2 * np.pi * (i + rng.uniform(-0.2, 0.2)) / k
            rad = rng.uniform(0.4, 0.8)
            off = np.array([(x1 - x0) / 2 * np.cos(ang), (y1 - y0) / 2 * np.sin(ang)])
            wps.append(nearest_free(g, centre + rad * off, within=reach))
        if rng.random() < 0.5:
            wps = wps[::-1]
        legs = [_route(grid, wps[i], wps[(i + 1) % k])[:-1] for i in range(k)]
        loop = chaikin(np.concatenate(legs), 2, closed=True)
        if not path_is_clear(safe, np.concatenate([loop, loop[:1]])):
            loop = np.concatenate(legs)
        span = np.ptp(loop, axis=0) / np.array([x1 - x0, y1 - y0])
        inside = cv2.pointPolygonTest(loop.astype(np.float32), tuple(map(float, centre)),
                                      False) > 0
        if inside and (span >= 0.5).all() and not _doubles_back(loop):
            break
    pts, arc = resample(loop, 0.02, closed=True)
    length = float(arc[-1] + np.linalg.norm(pts[-1] - pts[0]))
    return Beat(pts, arc, length, speed)


def beat_from_loop(loop: np.ndarray, speed: float) -> Beat:
    """A beat along a given closed loop of points (K >= 3, metres)."""
    loop = np.asarray(loop, dtype=float).reshape(-1, 2)
    if len(loop) < 3:
        raise ValueError(f"a guard's beat needs at least 3 points, got {len(loop)}")
    pts, arc = resample(loop, 0.02, closed=True)
    return Beat(pts, arc, float(arc[-1] + np.linalg.norm(pts[-1] - pts[0])), speed)


def guard_actor(actor_id: int, seed: int, grid: OccupancyGrid, n_frames: int, fps: float,
                door: np.ndarray, t_enter: float, *, extent: tuple | None = None,
                pause_probability: float = 0.5, route: np.ndarray | None = None) -> Actor:
    """A guard who walks in from ``door``, joins the beat and patrols it at a nearly constant
    speed, repeating; sometimes stops for a few seconds (the deviation a covert intruder must
    re-plan for). ``route``: the beat's closed loop (K, 2) metres (a site's own), else one is
    generated. info: beat, t_join, phase (arc length on the beat per frame, nan before),
    join_phase (where he joins it)."""
    rng = np.random.default_rng(seed)
    speed = float(rng.uniform(1.0, 1.25))
    beat = make_beat(grid, rng, speed, extent=extent) if route is None else beat_from_loop(route, speed)
    j = int(np.argmin(np.sum((beat.points - door) ** 2, axis=1)))
    entry = _route(grid, np.asarray(door, float), beat.points[j])
    entry_pts, _ = resample(entry, 0.02)
    entry_len = float(np.sum(np.linalg.norm(np.diff(entry_pts, axis=0), axis=1)))
    k0 = round(t_enter * fps)
    n_walk = n_frames - k0
    # phase profile: constant speed with a slow +-3 % wobble, optional pauses
    pauses = []
    if rng.random() < pause_probability:
        t_p = rng.uniform(12.0, 40.0)
        pauses.append((t_p, rng.uniform(3.0, 6.0)))
    t = np.arange(n_walk) / fps
    v = speed * (1 + 0.03 * np.sin(2 * np.pi * t / rng.uniform(15, 25) + rng.uniform(0, 6.3)))
    for tp, dur in pauses:
        v[(t >= tp) & (t < tp + dur)] = 0.0
    s = np.concatenate([[0.0], np.cumsum(v[:-1] / fps)]) if n_walk > 0 else np.zeros(0)
    on_entry = s < entry_len
    pos = np.empty((n_walk, 2))
    pos[on_entry] = _along(entry_pts, s[on_entry])
    phase = np.full(n_frames, np.nan)
    beat_s = s[~on_entry] - entry_len + beat.arc[j]
    pos[~on_entry] = beat.at(beat_s)[0]
    phase[k0:][~on_entry] = np.mod(beat_s, beat.length)
    tr = Track.empty(n_frames)
    _fill_motion(tr, k0, pos, fps, np.zeros(n_walk, bool))
    t_join = (k0 + int(np.argmax(~on_entry))) / fps if (~on_entry).any() else np.inf
    info = {"beat": beat, "t_join": t_join, "phase": phase, "join_phase": float(beat.arc[j]),
            "pauses": pauses, "speed": speed}
    return Actor(actor_id, "guard", seed, person_appearance(rng, guard=True), tr,
                 float(rng.uniform(0.82, 0.9)), info)


def standing_guard(actor_id: int, seed: int, grid: OccupancyGrid, n_frames: int, fps: float,
                   t_enter: float = 0.0) -> Actor:
    """A guard who stands still at a post, facing the site centre."""
    rng = np.random.default_rng(seed)
    g = inflate(grid, 0.6)
    x0, x1, y0, y1 = grid.extent
    p = nearest_free(g, np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)]),
                     within=main_region(inflate(grid, ROUTE_CLEARANCE)))
    head = float(np.arctan2((y0 + y1) / 2 - p[1], (x0 + x1) / 2 - p[0]))
    tr = Track.empty(n_frames)
    k0 = round(t_enter * fps)
    n = n_frames - k0
    _fill_motion(tr, k0, np.repeat(p[None], n, 0), fps, np.zeros(n, bool), start_heading=head)
    return Actor(actor_id, "guard", seed, person_appearance(rng, guard=True), tr,
                 float(rng.uniform(0.82, 0.9)), {"standing": True})


# --------------------------------------------------------------------- intruders and others


def overt_intruder(actor_id: int, seed: int, grid: OccupancyGrid, n_frames: int, fps: float,
                   start: np.ndarray, goal: np.ndarray, t_enter: float, role: str = "intruder"
                   ) -> Actor:
    """Walks START -> GOAL by a natural route at 0.8-1.4 m/s with a small lateral wander and
    occasional pauses, then leaves (absent after the goal)."""
    rng = np.random.default_rng(seed)
    path = _wander(_route(grid, start, goal), grid, rng, float(rng.uniform(0.04, 0.12)))
    pts, arc = resample(path, 0.02)
    length = float(arc[-1])
    pauses = []
    for _ in range(int(rng.integers(0, 3))):
        if rng.random() < 0.6:
            pauses.append((float(rng.uniform(0.2, 0.8) * length), float(rng.uniform(1.0, 3.0))))
    v0 = float(rng.uniform(0.8, 1.4))
    s = _walk_profile(length, v0, fps, rng, pauses)
    pos = _along(pts, s)
    tr = Track.empty(n_frames)
    _fill_motion(tr, round(t_enter * fps), pos, fps, np.zeros(len(pos), bool))
    return Actor(actor_id, role, seed, person_appearance(rng), tr, float(rng.uniform(0.82, 0.9)),
                 {"speed": v0, "pauses": pauses, "t_done": t_enter + len(pos) / fps})


def _side_point(sides: dict, name: str, rng: np.random.Generator) -> np.ndarray:
    """A random point on side ``name`` (a segment p-q) of the site."""
    p, q = (np.asarray(v, float) for v in sides[name])
    return p + rng.uniform(0, 1) * (q - p)


def _standing_spot(grid: OccupancyGrid, rng: np.random.Generator) -> np.ndarray:
    """A random free spot with room to stand, in the floor's main region."""
    x0, x1, y0, y1 = grid.extent
    return nearest_free(inflate(grid, 0.6), np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)]),
                        within=main_region(inflate(grid, ROUTE_CLEARANCE)))


def walker(actor_id: int, seed: int, grid: OccupancyGrid, n_frames: int, fps: float,
           sides: dict, t_enter: float) -> Actor:
    """An ordinary walker crossing the site between two random sides."""
    rng = np.random.default_rng(seed)
    names = sorted(sides)
    a, b = rng.choice(len(names), 2, replace=False)
    return overt_intruder(actor_id, seed, grid, n_frames, fps, _side_point(sides, names[a], rng),
                          _side_point(sides, names[b], rng), t_enter, role="walker")


def stander(actor_id: int, seed: int, grid: OccupancyGrid, n_frames: int, fps: float,
            sides: dict, stand_s: float) -> Actor:
    """Somebody in the scene from the first frame (the background's training frames): stands
    at a free spot for ``stand_s`` seconds, then walks off to a random side and leaves."""
    rng = np.random.default_rng(seed)
    p = _standing_spot(grid, rng)
    names = sorted(sides)
    side = names[int(rng.integers(len(names)))]
    away = overt_intruder(actor_id, seed, grid, n_frames, fps, p, _side_point(sides, side, rng),
                          stand_s, role="walker")
    k = min(round(stand_s * fps), n_frames)
    head = float(rng.uniform(-np.pi, np.pi))
    _fill_motion(away.track, 0, np.repeat(p[None], k, 0), fps, np.zeros(k, bool),
                 start_heading=head)
    away.info.update({"stand_s": stand_s})
    return away


def lingerer(actor_id: int, seed: int, grid: OccupancyGrid, n_frames: int, fps: float,
             sides: dict, t_enter: float, stand_s: float) -> Actor:
    """A walker who comes in from a random side at ``t_enter``, walks to a free spot, stands
    there for ``stand_s`` seconds (longer than the background takes to absorb what stays still),
    then walks off to another side and leaves."""
    rng = np.random.default_rng(seed)
    p = _standing_spot(grid, rng)
    names = sorted(sides)
    a, b = rng.choice(len(names), 2, replace=False)
    come = overt_intruder(actor_id, seed, grid, n_frames, fps, _side_point(sides, names[a], rng),
                          p, t_enter, role="walker")
    tr = come.track
    arrive = min(round(come.info["t_done"] * fps), n_frames)
    k = max(min(round(stand_s * fps), n_frames - arrive), 0)
    if k:
        head = float(tr.heading[arrive - 1]) if arrive > 0 else 0.0
        _fill_motion(tr, arrive, np.repeat(p[None], k, 0), fps, np.zeros(k, bool),
                     start_heading=head)
    away = overt_intruder(actor_id, seed + 1, grid, n_frames, fps, p,
                          _side_point(sides, names[b], rng), (arrive + k) / fps, role="walker")
    on = away.track.present
    for f in fields(Track):
        getattr(tr, f.name)[on] = getattr(away.track, f.name)[on]
    come.info.update({"t_stand": arrive / fps, "stand_s": k / fps,
                      "t_done": away.info["t_done"]})
    return come


def companion(actor_id: int, seed: int, grid: OccupancyGrid, lead: Actor, fps: float,
              gap_m: float = 0.6) -> Actor:
    """A walker beside ``lead``, ``gap_m`` to his left (centre to centre), along his route: two
    people side by side. Where the route passes too near an obstacle for two, the companion
    falls in behind (on the lead's own path, ``gap_m`` back)."""
    rng = np.random.default_rng(seed)
    tr = lead.track
    k = np.flatnonzero(tr.present)
    pos = np.column_stack([tr.x[k], tr.y[k]])
    h = tr.heading[k]
    beside = pos + gap_m * np.column_stack([-np.sin(h), np.cos(h)])
    free = inflate(grid, BODY_RADIUS).is_free_world
    # where the lead walked gap_m of path earlier (free): by distance along his path, so that the
    # companion stays behind him, not on him, where he stops
    walked = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pos, axis=0).T))])
    walked += 1e-9 * np.arange(len(walked))  # np.interp wants it increasing where he stands
    behind = np.column_stack([np.interp(walked - gap_m, walked, pos[:, j]) for j in (0, 1)])
    xy = np.where(free(beside)[:, None], beside, behind)
    if len(xy) >= 5:  # no jump where it switches between beside and behind
        pad = np.pad(xy, ((2, 2), (0, 0)), mode="edge")
        xy = np.mean([pad[i:i + len(xy)] for i in range(5)], axis=0)
        xy = np.where(free(xy)[:, None], xy, behind)
    out = Track.empty(len(tr.x))
    _fill_motion(out, int(k[0]), xy, fps, tr.crouched[k], start_heading=float(h[0]))
    return Actor(actor_id, "walker", seed, person_appearance(rng), out,
                 float(rng.uniform(0.82, 0.9)), {"beside": lead.id})


def robot_actor(actor_id: int, seed: int, grid: OccupancyGrid, n_frames: int, fps: float,
                t_enter: float = 0.0) -> Actor:
    """A friendly robot driving a loop at about 0.5 m/s."""
    rng = np.random.default_rng(seed)
    beat = make_beat(grid, rng, float(rng.uniform(0.4, 0.6)))
    k0 = round(t_enter * fps)
    n = n_frames - k0
    s = rng.uniform(0, beat.length) + beat.speed * np.arange(n) / fps
    pos = beat.at(s)[0]
    tr = Track.empty(n_frames)
    _fill_motion(tr, k0, pos, fps, np.zeros(n, bool))
    tr.stride[:] = 0.0
    app = Appearance((170, 170, 170), (55, 55, 58), (40, 40, 40), (0, 0, 0), (0, 0, 0), 1.0,
                     "robot")
    return Actor(actor_id, "robot", seed, app, tr, 0.85, {"beat": beat})
