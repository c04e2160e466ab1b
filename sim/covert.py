"""The covert intruder: a space-time search against the guard's predicted field of view and
the generalized visibility of the floor.

A person told to get across "without being seen by the guard" does two things: keeps out of
the guard's sight as it will be, and keeps out of open floor altogether, close to obstacles
and walls where few places could see him (the Dark Path idea, PAPER.md §5: every free cell a
potential observer). The guard's patrol is predictable (a beat walked at a nearly constant
speed), so from an observed phase on the beat the intruder predicts where the guard will be
and which free cells he will see (scorer.visibility.sentry_visibility: 180° about his
direction of motion, blocked by obstacles). On a coarse grid (cell ``cell`` metres, one step
every ``dt`` seconds, so moving costs crouched speed 0.45-0.64 m/s) a forward dynamic
programme over time finds the cheapest START -> GOAL schedule, with per step

    cost = 1 (time) + w_vis · V̂(c) + w_seen · seen(c, t) · (0.5 + proximity)
           + w_near · next-to-seen(c, t) + move cost,

V̂ the normalised generalized visibility (sim.planning.general_visibility_hat). Waiting in
place is one of the nine moves and costs the V̂ of where one waits, so the search hides behind
an obstacle (a low-V̂ cell) until the guard has passed rather than standing in the open.
Seeing is costly but finite: brief exposure is accepted when there is no other way. While
executing, the intruder compares the guard's actual position with the prediction; when they
differ by more than ``replan_error`` metres (the guard stopped, or walked faster) the phase is
re-estimated and the plan is re-made from where the intruder is; a guard who has stopped is
expected to stand where he is, looking the same way, for ``hold_s`` seconds before walking on
(if he moves earlier, or stays longer, the prediction is wrong again and the plan re-made).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from darkpath.scorer.grid import OccupancyGrid
from darkpath.scorer.visibility import sentry_visibility
from darkpath.sim.actors import (
    BODY_RADIUS,
    Actor,
    Beat,
    Track,
    _fill_motion,
    person_appearance,
)
from darkpath.sim.planning import PlanningError, general_visibility_hat, inflate, shortest_path

__all__ = ["CovertParams", "covert_intruder", "plan_covert"]

_MOVES = np.array([[0, 0], [0, 1], [0, -1], [1, 0], [-1, 0], [1, 1], [1, -1], [-1, 1], [-1, -1]])


@dataclass(frozen=True)
class CovertParams:
    cell: float = 0.2
    speed: float = 0.45  # crouched, straight moves; diagonals are sqrt(2) faster
    w_seen: float = 60.0
    w_near: float = 8.0
    w_vis: float = 8.0
    w_move: float = 0.3
    horizon_s: float = 90.0
    enter_window_s: float = 8.0
    hold_s: float = 4.0  # how long a guard seen standing still is expected to stay put
    replan_error: float = 0.8

    @property
    def dt(self) -> float:
        return self.cell / self.speed


class _Coarse:
    """The coarse planning grid over the site and the generalized visibility V̂ of its cells."""

    def __init__(self, grid: OccupancyGrid, p: CovertParams) -> None:
        self.grid = grid
        x0, x1, y0, y1 = grid.extent
        self.shape = (int((y1 - y0) // p.cell), int((x1 - x0) // p.cell))
        rows, cols = self.shape
        yy, xx = np.mgrid[0:rows, 0:cols]
        self.centres = np.stack([x0 + (xx + 0.5) * p.cell, y0 + (yy + 0.5) * p.cell], -1)
        safe = inflate(grid, BODY_RADIUS + 0.05)
        self.free = safe.is_free_world(self.centres)
        self.fine_rc = grid.world_to_cell(self.centres)
        vhat = general_visibility_hat(grid)
        self.vhat = np.where(self.free, np.nan_to_num(vhat[self.fine_rc[..., 0],
                                                          self.fine_rc[..., 1]], nan=1.0), 1.0)
        # exposure: the cell's V̂ as a quantile among the site's free cells (0 the darkest,
        # 1 the most open), so that "out of the open floor" means the same on every site
        ranked = np.sort(vhat[np.isfinite(vhat)])
        self.exposure = np.where(self.free, np.searchsorted(ranked, self.vhat) / len(ranked), 1.0)

    def cell_of(self, xy: np.ndarray) -> tuple[int, int]:
        d = np.sum((self.centres - np.asarray(xy)) ** 2, axis=-1)
        d[~self.free] = np.inf
        r, c = np.unravel_index(int(np.argmin(d)), self.shape)
        return int(r), int(c)


class _Exposure:
    """Predicted guard visibility on the coarse grid, memoised by quantised beat phase."""

    def __init__(self, coarse: _Coarse, beat: Beat, d_max: float) -> None:
        self.coarse = coarse
        self.beat = beat
        self.d_max = d_max
        self.memo: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def at_phase(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        q = round(float(np.mod(s, self.beat.length)) / 0.1)
        if q not in self.memo:
            xy, head = self.beat.at(q * 0.1)
            vis = sentry_visibility(self.coarse.grid, xy[0], float(head[0]))
            rc = self.coarse.fine_rc
            seen = vis[rc[..., 0], rc[..., 1]] & self.coarse.free
            d = np.linalg.norm(self.coarse.centres - xy[0], axis=-1)
            prox = np.clip(1 - d / self.d_max, 0, 1) * seen
            near = cv2.dilate(seen.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
            self.memo[q] = (seen.astype(np.float32) * (0.5 + prox).astype(np.float32),
                            (near & ~seen).astype(np.float32))
        return self.memo[q]


def _shift(a: np.ndarray, dr: int, dc: int, fill: float) -> np.ndarray:
    """out[r, c] = a[r - dr, c - dc] (value arriving from the cell at (r - dr, c - dc))."""
    out = np.full_like(a, fill)
    rows, cols = a.shape
    rs = slice(max(dr, 0), rows + min(dr, 0))
    cs = slice(max(dc, 0), cols + min(dc, 0))
    rs2 = slice(max(-dr, 0), rows + min(-dr, 0))
    cs2 = slice(max(-dc, 0), cols + min(-dc, 0))
    out[rs, cs] = a[rs2, cs2]
    return out


def _predicted_phase(phase0: float, speed: float, elapsed: float, hold_s: float) -> float:
    return phase0 + speed * max(elapsed - hold_s, 0.0)


def plan_covert(coarse: _Coarse, expo: _Exposure, p: CovertParams, start: tuple[int, int],
                goal: tuple[int, int], phase0: float, enter_window: int = 0,
                hold_s: float = 0.0) -> tuple[list[tuple[int, int]], int]:
    """Cheapest schedule of coarse cells (one per dt) from start to goal, the guard at beat
    phase ``phase0`` at step 0, standing there for ``hold_s`` seconds (he has been seen to
    stop) and then walking on at beat.speed. ``enter_window``: for that many
    steps the intruder may still wait outside the door, looking in; waiting there is unseen
    but costs as much as standing in the doorway (time and the doorway's V̂), so a long wait is
    done hidden inside, behind an obstacle, and the door only serves to time the entry.
    Returns the schedule (one cell per step from step 0) and the step at which it enters."""
    rows, cols = coarse.shape
    steps = int(p.horizon_s / p.dt)
    free = coarse.free
    diag = np.hypot(1, 1)
    move_cost = np.array([0.0] + [p.w_move] * 4 + [p.w_move * diag] * 4, np.float32)
    # diagonal moves need both orthogonal neighbours free (no corner cutting)
    D = np.full(coarse.shape, np.inf, np.float32)
    D[start] = 0.0
    back = np.zeros((steps + 1, rows, cols), np.int8)
    best_goal = (np.inf, -1)
    static = (1.0 + p.w_vis * coarse.exposure).astype(np.float32)
    static[~free] = np.inf
    free_f = np.where(free, 0.0, np.inf).astype(np.float32)
    diag_ok = {}
    for m, (dr, dc) in enumerate(_MOVES):
        if dr and dc:
            # moving (dr, dc) into (r, c): came from (r-dr, c-dc); needs (r-dr, c) and (r, c-dc)
            a = _shift(free_f, dr, 0, np.inf)
            b = _shift(free_f, 0, dc, np.inf)
            diag_ok[m] = np.maximum(a, b)
    for k in range(1, steps + 1):
        seen, near = expo.at_phase(_predicted_phase(phase0, expo.beat.speed, k * p.dt, hold_s))
        cand = np.empty((9, rows, cols), np.float32)
        for m, (dr, dc) in enumerate(_MOVES):
            c = _shift(D, dr, dc, np.inf) + move_cost[m]
            if m in diag_ok:
                c = c + diag_ok[m]
            cand[m] = c
        arg = np.argmin(cand, axis=0)
        D = np.take_along_axis(cand, arg[None], 0)[0] + static + p.w_seen * seen + p.w_near * near
        back[k] = arg
        if k <= enter_window and D[start] > k * static[start]:
            D[start] = k * static[start]  # still outside the door, unseen
            back[k][start] = -1
        if D[goal] < best_goal[0]:
            best_goal = (float(D[goal]), k)
    if not np.isfinite(best_goal[0]):
        raise PlanningError(f"covert planner: goal {goal} unreachable within {p.horizon_s} s")
    k = best_goal[1]
    cell = goal
    path = [cell]
    entry = 0
    while k > 0:
        m = int(back[k][cell])
        if m < 0:  # entered here
            path.extend([cell] * k)
            entry = k
            break
        dr, dc = _MOVES[m]
        cell = (cell[0] - int(dr), cell[1] - int(dc))
        path.append(cell)
        k -= 1
    return path[::-1], entry


def covert_intruder(actor_id: int, seed: int, grid: OccupancyGrid, n_frames: int, fps: float,
                    start: np.ndarray, goal: np.ndarray, t_enter: float, guard: Actor,
                    params: CovertParams | None = None) -> Actor:
    """START -> GOAL without being seen by ``guard``: crouched, hiding and waiting, re-planning
    when the guard deviates from his predicted beat. Absent before entry and after the goal.
    info: t_enter (actual), t_done, replans, plan_steps."""
    p = params or CovertParams()
    rng = np.random.default_rng(seed)
    beat: Beat = guard.info["beat"]
    coarse = _Coarse(grid, p)
    x0, x1, y0, y1 = grid.extent
    expo = _Exposure(coarse, beat, float(np.hypot(x1 - x0, y1 - y0)))
    sc, gc = coarse.cell_of(start), coarse.cell_of(goal)
    phase = guard.info["phase"]

    def guard_phase(t: float) -> float:
        k = min(max(round(t * fps), 0), n_frames - 1)
        v = phase[k]
        return float(v) if np.isfinite(v) else float(guard.info["join_phase"])

    def guard_stopped(t: float) -> bool:
        k1 = min(max(round(t * fps), 0), n_frames - 1)
        k0 = max(k1 - round(0.5 * fps), 0)
        return bool(np.hypot(guard.track.x[k1] - guard.track.x[k0],
                             guard.track.y[k1] - guard.track.y[k0]) < 0.1)

    plan_t0 = t_enter
    phase0 = guard_phase(plan_t0)
    hold = 0.0
    try:
        plan, k = plan_covert(coarse, expo, p, sc, gc, phase0,
                              enter_window=int(p.enter_window_s / p.dt))
    except PlanningError:
        # a goal too far to creep to within the horizon (a large floor): allow twice the
        # time to creep the shortest route, for the waits on the way
        route = shortest_path(inflate(grid, BODY_RADIUS + 0.05), coarse.centres[sc],
                              coarse.centres[gc])
        creep_s = float(np.sum(np.linalg.norm(np.diff(route, axis=0), axis=1))) / p.speed
        p = replace(p, horizon_s=max(1.5 * p.horizon_s, 2.0 * creep_s))
        plan, k = plan_covert(coarse, expo, p, sc, gc, phase0,
                              enter_window=int(p.enter_window_s / p.dt))
    k = min(k + 1, len(plan) - 1)  # outside at step k, through the door at the next step
    cells = [plan[k]]
    times = [plan_t0 + k * p.dt]
    replans = 0
    t_end = n_frames / fps
    while cells[-1] != gc and k + 1 < len(plan):
        k += 1
        t = plan_t0 + k * p.dt
        if t < t_end and replans < 100:
            pred, _ = beat.at(_predicted_phase(phase0, beat.speed, t - plan_t0, hold))
            f = min(round(t * fps), n_frames - 1)
            actual = np.array([guard.track.x[f], guard.track.y[f]])
            off_plan = np.linalg.norm(pred[0] - actual) > p.replan_error
            if off_plan or (t - plan_t0 >= hold and guard_stopped(t)):
                # the guard is not where he should be, or stands still where he should walk
                # on: re-plan from here, from his phase now
                replans += 1
                plan_t0 = times[-1]
                phase0 = guard_phase(plan_t0)
                hold = p.hold_s if guard_stopped(t) else 0.0
                plan, k = plan_covert(coarse, expo, p, cells[-1], gc, phase0, hold_s=hold)
                continue
        cells.append(plan[k])
        times.append(t)
    # coarse schedule -> per-frame positions: cell centres at their times, smoothed a little
    xy = coarse.centres[tuple(np.array(cells).T)]
    xy[0] = start  # through the door
    xy = np.concatenate([xy, np.asarray(goal, float)[None]])
    tt = np.concatenate([times, [times[-1] + 0.8]])
    fr = np.arange(round(tt[0] * fps), round(tt[-1] * fps)) / fps
    pos = np.stack([np.interp(fr, tt, xy[:, 0]), np.interp(fr, tt, xy[:, 1])], -1)
    w = max(int(0.5 * fps), 1)
    ker = np.ones(w) / w
    pad = np.pad(pos, ((w, w), (0, 0)), mode="edge")
    sm = np.stack([np.convolve(pad[:, j], ker, mode="same")[w:-w] for j in range(2)], -1)
    safe = inflate(grid, BODY_RADIUS)
    ok = safe.is_free_world(sm)
    sm[~ok] = pos[~ok]
    tr = Track.empty(n_frames)
    k0 = round(tt[0] * fps)
    if k0 < 0:
        sm, k0 = sm[-k0:], 0
    _fill_motion(tr, k0, sm, fps, np.ones(len(sm), bool))
    app = person_appearance(rng)
    return Actor(actor_id, "intruder", seed, app, tr, float(rng.uniform(0.82, 0.9)),
                 {"t_enter": float(tt[0]), "t_done": float(tt[-1]), "replans": replans,
                  "plan_steps": len(cells)})

