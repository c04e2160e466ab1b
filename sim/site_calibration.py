"""Calibration without labelled runs: simulate a guard, covert and overt people on a user's own
map (the guards' beat from the site file, or generated), score their true trajectories with
the scorer's metrics (sampled at the tracker's rate) and fit the covert score on them.

Runs alternate covert / overt and the two behaviour families (sim.experiment.FAMILIES), so
the fit is not one way of hiding; ``workers`` processes share the map and its generalized
visibility. The result is cached by the map's digest (see :func:`calibration_path`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from darkpath.scorer.classifier import (
    DEFAULT_FEATURES,
    Calibration,
    calibrate,
    feature_matrix,
    seen_features,
)
from darkpath.scorer.grid import OccupancyGrid
from darkpath.scorer.metrics import GuardTrack, MetricParams, map_context, track_metrics
from darkpath.sim import planning
from darkpath.sim.experiment import FAMILIES, LABELS, simulate
from darkpath.sim.planning import PlanningError, main_region
from darkpath.sim.sites import Site

__all__ = ["calibration_path", "simulate_calibration", "site_from_grid"]

SAMPLE_HZ = 5.0  # trajectories are scored at about a tracker's update rate
MAX_ATTEMPTS = 5
_worker: dict = {}


def site_from_grid(grid: OccupancyGrid, name: str = "site") -> Site:
    """A Site made of a map alone (no cameras, no boxes): enough to simulate trajectories.
    Only the largest free region is walked (the rest becomes occupied): people cannot reach
    a closed-off room, and the generator draws start, goal and beat inside one region."""
    main = OccupancyGrid(~main_region(grid), grid.resolution, grid.origin)
    return Site(name, main.extent, [], main, [], np.zeros((0, 2)))


def calibration_path(folder: Path, grid: OccupancyGrid) -> Path:
    """Where the simulated calibration of this map is kept: by the map content's digest."""
    return Path(folder) / f"scorer_calibration_{grid.digest()}.json"


def _init(grid: OccupancyGrid, vhat: np.ndarray, params: MetricParams,
          beat: np.ndarray | None) -> None:
    site = site_from_grid(grid)
    planning._vhat_cache[site.grid.digest()] = vhat  # the workers reuse the parent's V̂
    _worker.update(site=site, vhat=vhat, params=params, beat=beat,
                   ctx=map_context(grid, vhat, params))


def _one(job: tuple[int, str, str]) -> dict:
    seed, label, family = job
    w = _worker
    site: Site = w["site"]
    for attempt in range(MAX_ATTEMPTS):  # a draw can fall where no route fits: draw again
        try:
            sc = simulate(site, label=label, seed=seed + 7919 * attempt, family=family,
                          beat=w["beat"])
            break
        except PlanningError:
            if attempt == MAX_ATTEMPTS - 1:
                raise
    step = max(1, round(15.0 / SAMPLE_HZ))

    def samples(actor) -> tuple[np.ndarray, np.ndarray]:
        k = np.flatnonzero(actor.track.present[: sc.n_frames])[::step]
        return k / 15.0, np.stack([actor.track.x[k], actor.track.y[k]], 1)

    gt, gxy = samples(sc.guard)
    t, xy = samples(sc.intruder)
    m = track_metrics(site.grid, t, xy, [GuardTrack(gt, gxy)], w["vhat"], w["params"],
                      context=w["ctx"]).to_dict()
    m["label"] = label
    return m


def simulate_calibration(
    grid: OccupancyGrid,
    vhat: np.ndarray,
    n_runs: int,
    params: MetricParams | None = None,
    beat: np.ndarray | None = None,
    seed: int = 0,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Calibration:
    """Fit DEFAULT_FEATURES on ``n_runs`` (>= 4) simulated runs on ``grid``."""
    if n_runs < 4:
        raise ValueError(f"--simulate needs at least 4 runs (2 covert, 2 overt), got {n_runs}")
    p = params or MetricParams()
    jobs = [(seed * 100_000 + i + 1, LABELS[i % 2], FAMILIES[(i // 2) % 2]) for i in range(n_runs)]
    n_workers = workers if workers is not None else min(2, os.cpu_count() or 1)
    rows: list[dict] = []
    if n_workers <= 1:
        _init(grid, vhat, p, beat)
        for job in jobs:
            rows.append(_one(job))
            if progress:
                progress(len(rows), n_runs)
    else:
        with ProcessPoolExecutor(n_workers, initializer=_init,
                                 initargs=(grid, vhat, p, beat)) as pool:
            for m in pool.map(_one, jobs):
                rows.append(m)
                if progress:
                    progress(len(rows), n_runs)
    y = np.array([r["label"] == "covert" for r in rows])
    x, usable = seen_features(feature_matrix(rows, DEFAULT_FEATURES), DEFAULT_FEATURES)
    if not usable:
        raise ValueError("no feature could be computed on the simulated runs")
    cal = calibrate(x, y, usable)
    if not math.isfinite(cal.bias):
        raise ValueError("the calibration on simulated runs did not converge")
    return cal
