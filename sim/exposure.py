"""Ground-truth exposure of the intruder to the guards (the paper's sentry-visibility metric,
computed on true positions; scorer.visibility.sentry_proximity does the seeing).

Over the frames where the intruder is present: ``seen_fraction`` is the fraction of frames in
which some guard's 180° field of view (blocked by obstacles) contains the intruder's cell;
``mean_proximity`` the mean of the proximity 1 - d / d_max (0 when unseen), d_max the map
diagonal. Both are lower for an intruder who hides.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from darkpath.scorer.grid import OccupancyGrid, load_map
from darkpath.scorer.visibility import sentry_proximity_many

__all__ = ["exposure", "exposure_arrays", "exposure_from_truth"]


def exposure_arrays(grid: OccupancyGrid, guards: np.ndarray, intruder: np.ndarray) -> dict:
    """guards (T, G, 3) x, y, heading (nan where absent); intruder (T, 2) (nan where absent)."""
    x0, x1, y0, y1 = grid.extent
    d_max = float(np.hypot(x1 - x0, y1 - y0))
    seen, prox = [], []
    for k in np.nonzero(np.isfinite(intruder[:, 0]))[0]:
        g = guards[k][np.isfinite(guards[k, :, 0])]
        v, p = sentry_proximity_many(grid, g[:, :2], g[:, 2], intruder[k][None], d_max=d_max)
        seen.append(bool(v[0]))
        prox.append(float(p[0]))
    if not seen:
        return {"frames": 0, "seen_fraction": 0.0, "mean_proximity": 0.0}
    return {"frames": len(seen), "seen_fraction": float(np.mean(seen)),
            "mean_proximity": float(np.mean(prox))}


def exposure(grid: OccupancyGrid, actors: list, n_frames: int) -> dict:
    """Exposure of the actor with role 'intruder' to every actor with role 'guard'."""
    guards = [a for a in actors if a.role == "guard"]
    intr = next(a for a in actors if a.role == "intruder")
    g = np.full((n_frames, len(guards), 3), np.nan)
    for j, a in enumerate(guards):
        m = a.track.present[:n_frames]
        g[m, j] = np.stack([a.track.x, a.track.y, a.track.heading], -1)[:n_frames][m]
    it = np.full((n_frames, 2), np.nan)
    m = intr.track.present[:n_frames]
    it[m] = np.stack([intr.track.x, intr.track.y], -1)[:n_frames][m]
    return exposure_arrays(grid, g, it)


def exposure_from_truth(run_dir: str | Path) -> dict:
    """The same figures read back from a run folder's truth.csv, run.json and map.yaml."""
    run_dir = Path(run_dir)
    run = json.loads((run_dir / "run.json").read_text())
    grid = load_map(run_dir / "map.yaml")
    rows = list(csv.DictReader((run_dir / "truth.csv").read_text().splitlines()))
    n = max(int(r["frame"]) for r in rows) + 1
    gids = list(run["guard_ids"])
    g = np.full((n, len(gids), 3), np.nan)
    it = np.full((n, 2), np.nan)
    for r in rows:
        k, aid = int(r["frame"]), int(r["actor_id"])
        if aid in gids:
            g[k, gids.index(aid)] = (float(r["x"]), float(r["y"]), float(r["heading"]))
        elif aid == run["intruder_id"]:
            it[k] = (float(r["x"]), float(r["y"]))
    return exposure_arrays(grid, g, it)
