"""Small crafted sites for the scorer tests (imported by the test modules)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from darkpath.scorer.dark_path import dark_path, normalised_visibility
from darkpath.scorer.grid import OccupancyGrid, save_map
from darkpath.scorer.visibility import general_visibility

RES = 0.25


def hall_with_corridor() -> OccupancyGrid:
    """A 15 x 10 m site: an open hall (rows 0-27) and, behind a wall (rows 28-29, open at both
    ends), a narrow back corridor (rows 30-33); the rest is solid."""
    occ = np.zeros((40, 60), dtype=bool)
    occ[28:30, 5:55] = True
    occ[34:, :] = True
    return OccupancyGrid(occ, RES, (0.0, 0.0))


def hall_vhat(grid: OccupancyGrid) -> np.ndarray:
    return normalised_visibility(general_visibility(grid))


START = np.array([0.6, 4.1])  # left end of the hall
GOAL = np.array([14.4, 4.1])


def walk(path_xy: np.ndarray, speed: float, dt: float, t0: float = 0.0):
    """Resample a polyline at constant speed: (t, xy)."""
    seg = np.hypot(*np.diff(path_xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(2, int(s[-1] / (speed * dt)) + 1)
    q = np.linspace(0.0, s[-1], n)
    xy = np.stack([np.interp(q, s, path_xy[:, 0]), np.interp(q, s, path_xy[:, 1])], 1)
    return t0 + np.arange(n) * (s[-1] / speed) / (n - 1), xy


def guard_patrol(duration: float, dt: float):
    """A guard walking back and forth along y = 2 m in the hall."""
    t = np.arange(0.0, duration + dt, dt)
    x = 7.5 + 6.0 * np.cos(2 * np.pi * t / 40.0)  # starts at the right end, walking -x
    return t, np.stack([x, np.full_like(x, 2.0)], 1)


def write_run(folder: Path, grid: OccupancyGrid, vhat: np.ndarray, covert: bool, seed: int) -> Path:
    """A run folder in the simulator's layout with a truth.csv: guard 1, intruder 2."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    save_map(grid, folder / "map.yaml")
    path = dark_path(grid, START, GOAL, vhat, 6.0 if covert else 0.0).xy
    speed = rng.uniform(0.6, 0.9) if covert else rng.uniform(1.1, 1.5)
    t, xy = walk(path, speed, 0.2)
    xy = xy + rng.normal(0.0, 0.03, xy.shape)
    xy = np.clip(xy, 0.05, None)
    gt, gxy = guard_patrol(t[-1], 0.2)
    rows = ["t,frame,actor_id,role,x,y,heading,posture"]
    for k, (tt, p) in enumerate(zip(gt, gxy, strict=True)):
        rows.append(f"{tt:.3f},{k},1,guard,{p[0]:.4f},{p[1]:.4f},0.0,upright")
    for k, (tt, p) in enumerate(zip(t, xy, strict=True)):
        rows.append(f"{tt:.3f},{k},2,intruder,{p[0]:.4f},{p[1]:.4f},0.0,upright")
    (folder / "truth.csv").write_text("\n".join(rows) + "\n")
    run = {
        "label": "covert" if covert else "overt",
        "intruder_id": 2,
        "guard_ids": [1],
        "seed": seed,
        "start": START.tolist(),
        "goal": GOAL.tolist(),
        "fps": 5.0,
        "duration_s": float(t[-1]),
        "site": "hall",
    }
    (folder / "run.json").write_text(json.dumps(run))
    return folder
