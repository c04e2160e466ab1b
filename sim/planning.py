"""Paths on the occupancy grid: clearance inflation, shortest paths, string pulling, smoothing,
arc-length resampling, and the normalised generalized visibility a person hiding avoids. Line of
sight is scorer.visibility.line_of_sight and the generalized map scorer.visibility's (one rule)."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from darkpath.scorer.dark_path import normalised_visibility
from darkpath.scorer.grid import OccupancyGrid, free_components
from darkpath.scorer.visibility import general_visibility, line_of_sight
from darkpath.sim.sites import clearance

__all__ = [
    "PlanningError",
    "chaikin",
    "general_visibility_hat",
    "inflate",
    "main_region",
    "nearest_free",
    "path_is_clear",
    "resample",
    "shortest_path",
    "string_pull",
]


class PlanningError(ValueError):
    """No route exists (start or goal blocked, or disconnected)."""


def inflate(grid: OccupancyGrid, radius: float) -> OccupancyGrid:
    """Cells closer than ``radius`` metres to an obstacle or the map edge become occupied."""
    return OccupancyGrid(clearance(grid) < radius, grid.resolution, grid.origin)


def main_region(grid: OccupancyGrid) -> np.ndarray:
    """bool (rows, cols): the grid's largest free region, where a route from any cell reaches
    every other (a room closed off, or a pocket behind furniture, is outside it)."""
    labels = free_components(grid)
    if not (labels > 0).any():
        raise PlanningError("the map has no free cell")
    return labels == int(np.argmax(np.bincount(labels[labels > 0].ravel())))


def nearest_free(grid: OccupancyGrid, xy: np.ndarray, within: np.ndarray | None = None
                 ) -> np.ndarray:
    """The free cell centre nearest to ``xy`` (world metres); with ``within`` (bool, the grid's
    shape), the nearest that is also inside it."""
    free = np.argwhere(grid.free if within is None else grid.free & within)
    if len(free) == 0:
        raise PlanningError("the map has no free cell")
    centres = grid.cell_to_world(free)
    return centres[np.argmin(np.sum((centres - np.asarray(xy)) ** 2, axis=1))]


_vhat_cache: dict[str, np.ndarray] = {}


def general_visibility_hat(grid: OccupancyGrid) -> np.ndarray:
    """V̂: the generalized visibility map (PAPER.md §4, every free cell a potential observer)
    divided by its maximum, NaN at obstacles (scorer.dark_path.normalised_visibility). Computed
    once per map content (keyed by ``grid.digest()``) and kept for the process."""
    key = grid.digest()
    if key not in _vhat_cache:
        _vhat_cache[key] = normalised_visibility(general_visibility(grid))
    return _vhat_cache[key]


_graph_cache: dict[str, tuple] = {}


def _graph(grid: OccupancyGrid):
    key = grid.digest()
    if key in _graph_cache:
        return _graph_cache[key]
    rows, cols = grid.shape
    free = grid.free
    idx = np.full(grid.shape, -1, np.int64)
    cells = np.argwhere(free)
    idx[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
    src, dst, wts = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r2, c2 = cells[:, 0] + dr, cells[:, 1] + dc
        ok = (r2 >= 0) & (r2 < rows) & (c2 >= 0) & (c2 < cols)
        ok[ok] &= free[r2[ok], c2[ok]]
        if dr and dc:  # no corner cutting
            ok[ok] &= free[cells[ok, 0] + dr, cells[ok, 1]] & free[cells[ok, 0], cells[ok, 1] + dc]
        a = idx[cells[ok, 0], cells[ok, 1]]
        b = idx[r2[ok], c2[ok]]
        w = np.full(len(a), np.hypot(dr, dc) * grid.resolution)
        src += [a, b]
        dst += [b, a]
        wts += [w, w]
    n = len(cells)
    g = coo_matrix((np.concatenate(wts), (np.concatenate(src), np.concatenate(dst))),
                   shape=(n, n)).tocsr()
    _graph_cache[key] = (g, idx, cells)
    return _graph_cache[key]


def shortest_path(grid: OccupancyGrid, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """8-connected shortest path between the free cells containing start and goal; (K, 2)
    world points from start to goal (the exact endpoints included)."""
    g, idx, cells = _graph(grid)
    rc = grid.world_to_cell(np.array([start, goal], float))
    if not grid.in_bounds(rc).all() or not grid.free[rc[:, 0], rc[:, 1]].all():
        raise PlanningError(f"start {start} or goal {goal} is not in free space")
    a, b = idx[rc[0, 0], rc[0, 1]], idx[rc[1, 0], rc[1, 1]]
    _, pred = dijkstra(g, indices=int(a), return_predecessors=True)
    if pred[b] < 0 and a != b:
        raise PlanningError(f"no route from {start} to {goal}")
    chain = [int(b)]
    while chain[-1] != a:
        chain.append(int(pred[chain[-1]]))
    pts = grid.cell_to_world(cells[chain[::-1]])
    pts[0], pts[-1] = start, goal
    return pts


def path_is_clear(grid: OccupancyGrid, pts: np.ndarray) -> bool:
    """Every consecutive segment of the polyline has line of sight on ``grid``."""
    rc = grid.world_to_cell(pts)
    if not grid.in_bounds(rc).all():
        return False
    return bool(line_of_sight(grid, rc[:-1], rc[1:]).all())


def string_pull(grid: OccupancyGrid, pts: np.ndarray) -> np.ndarray:
    """Greedy shortcutting: from each kept point jump to the farthest point still in sight."""
    rc = grid.world_to_cell(pts)
    out = [0]
    i = 0
    n = len(pts)
    while i < n - 1:
        cand = np.arange(i + 1, n)
        ok = line_of_sight(grid, np.repeat(rc[i : i + 1], len(cand), 0), rc[cand])
        j = int(cand[np.nonzero(ok)[0].max()]) if ok.any() else i + 1
        out.append(j)
        i = j
    return pts[out]


def chaikin(pts: np.ndarray, iterations: int = 3, closed: bool = False) -> np.ndarray:
    """Corner cutting (Chaikin); endpoints kept for open paths."""
    p = np.asarray(pts, float)
    for _ in range(iterations):
        if len(p) < 3:
            break
        q = p if not closed else np.concatenate([p, p[:1]])
        a = 0.75 * q[:-1] + 0.25 * q[1:]
        b = 0.25 * q[:-1] + 0.75 * q[1:]
        mid = np.stack([a, b], 1).reshape(-1, 2)
        p = mid if closed else np.concatenate([p[:1], mid[1:-1], p[-1:]])
    return p


def resample(pts: np.ndarray, step: float, closed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``step`` metres along the polyline; returns (points (K, 2), arc length (K,)).
    For a closed polyline the last point is not repeated."""
    p = np.asarray(pts, float)
    if closed:
        p = np.concatenate([p, p[:1]])
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    if total <= 0:
        return p[:1].copy(), np.zeros(1)
    q = np.arange(0.0, total, step) if closed else np.append(np.arange(0.0, total, step), total)
    out = np.stack([np.interp(q, s, p[:, 0]), np.interp(q, s, p[:, 1])], -1)
    return out, q
