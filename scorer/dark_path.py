"""The covert path transform (Dark Path, Marzouqi & Jarvis 2006; PAPER.md §5) and the
dark-path conformity of a track.

DP(c) = min over the 8 neighbours n of DP(n) + step(c, n) · (1 + α · V̂(c)), DP(goal) = 0,
with step = 1 or √2 cells times the resolution and V̂ the generalized visibility normalised to
[0, 1]. A diagonal step is allowed only when both cells it cuts past are free (the same corner
rule as line of sight). α = 0 gives the shortest path. The path descends DP from the start.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
from numba import njit

from darkpath.scorer.grid import MapError, OccupancyGrid

__all__ = [
    "DEFAULT_ALPHA",
    "DarkPath",
    "covert_path_transform",
    "dark_path",
    "mean_distance_to_path",
    "normalised_visibility",
    "path_conformity",
]

DEFAULT_ALPHA = 4.0
_SQRT2 = float(np.sqrt(2.0))
_NEIGHBOURS = np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=np.int64)


def normalised_visibility(general_vis: np.ndarray) -> np.ndarray:
    """V̂: the generalized map divided by its maximum, float64 in [0, 1]; NaN at obstacles."""
    vis = np.asarray(general_vis)
    out = np.full(vis.shape, np.nan)
    free = vis >= 0
    top = vis[free].max() if free.any() else 0
    out[free] = vis[free] / top if top > 0 else 0.0
    return out


@njit(cache=True)
def _step(occ, r, c, nr, nc, diagonal):
    """Length of the move (r, c) -> (nr, nc) in cells; -1 where it leaves the map, enters an
    obstacle or cuts an obstacle's corner."""
    rows, cols = occ.shape
    if nr < 0 or nr >= rows or nc < 0 or nc >= cols or occ[nr, nc]:
        return -1.0
    if diagonal:
        if occ[nr, c] or occ[r, nc]:
            return -1.0
        return 1.4142135623730951
    return 1.0


@njit(cache=True)
def _transform(occ, vhat, alpha, goal_r, goal_c, nbrs):
    rows, cols = occ.shape
    dist = np.full((rows, cols), np.inf)
    done = np.zeros((rows, cols), dtype=np.bool_)
    dist[goal_r, goal_c] = 0.0
    heap = [(0.0, goal_r * cols + goal_c)]
    while len(heap) > 0:
        d, idx = heapq.heappop(heap)
        r = idx // cols
        c = idx - r * cols
        if done[r, c]:
            continue
        done[r, c] = True
        for k in range(8):
            nr = r + nbrs[k, 0]
            nc = c + nbrs[k, 1]
            step = _step(occ, r, c, nr, nc, k >= 4)
            if step < 0.0 or done[nr, nc]:
                continue
            # the cost of leaving (nr, nc) towards (r, c): weighted by V̂ of the cell left
            nd = d + step * (1.0 + alpha * vhat[nr, nc])
            if nd < dist[nr, nc]:
                dist[nr, nc] = nd
                heapq.heappush(heap, (nd, nr * cols + nc))
    return dist


@njit(cache=True)
def _descend(occ, vhat, alpha, dist, r, c, nbrs):
    rows, cols = occ.shape
    path = np.empty((rows * cols, 2), dtype=np.int64)
    n = 0
    path[0, 0] = r
    path[0, 1] = c
    n = 1
    while dist[r, c] > 0.0:
        best = np.inf
        br = -1
        bc = -1
        for k in range(8):
            nr = r + nbrs[k, 0]
            nc = c + nbrs[k, 1]
            step = _step(occ, r, c, nr, nc, k >= 4)
            if step < 0.0:
                continue
            v = dist[nr, nc] + step * (1.0 + alpha * vhat[r, c])
            if v < best and dist[nr, nc] < dist[r, c]:
                best = v
                br = nr
                bc = nc
        if br < 0:
            break
        r = br
        c = bc
        path[n, 0] = r
        path[n, 1] = c
        n += 1
    return path[:n].copy()


def _check_alpha_vhat(grid: OccupancyGrid, vhat: np.ndarray | None, alpha: float) -> np.ndarray:
    if not (alpha >= 0) or not np.isfinite(alpha):
        raise ValueError(f"alpha must be a finite number >= 0, got {alpha}")
    if vhat is None:
        if alpha != 0:
            raise ValueError("alpha > 0 needs the normalised visibility map vhat")
        return np.zeros(grid.shape)
    vhat = np.asarray(vhat, dtype=float)
    if vhat.shape != grid.shape:
        raise ValueError(f"vhat has shape {vhat.shape}, the map {grid.shape}")
    return np.where(grid.free, np.nan_to_num(vhat, nan=0.0), 0.0)


def _free_cell(grid: OccupancyGrid, xy: np.ndarray, what: str) -> np.ndarray:
    xy = np.asarray(xy, dtype=float).reshape(2)
    rc = grid.world_to_cell(xy)
    if not grid.in_bounds(rc):
        raise MapError(f"{what} ({xy[0]:.3f}, {xy[1]:.3f}) m is outside the map")
    if grid.occupied[rc[0], rc[1]]:
        raise MapError(f"{what} ({xy[0]:.3f}, {xy[1]:.3f}) m lies in an obstacle")
    return rc


def covert_path_transform(
    grid: OccupancyGrid, goal_xy: np.ndarray, vhat: np.ndarray | None, alpha: float
) -> np.ndarray:
    """DP (metres of weighted path) from every free cell to the goal; inf where unreachable."""
    vhat = _check_alpha_vhat(grid, vhat, alpha)
    g = _free_cell(grid, goal_xy, "goal")
    dist = _transform(grid.occupied, vhat, float(alpha), int(g[0]), int(g[1]), _NEIGHBOURS)
    return dist * grid.resolution


@dataclass(frozen=True)
class DarkPath:
    """A path from start to goal: cells (K, 2) (row, col), their centres xy (K, 2) metres,
    the transform's cost (weighted metres) and the plain length in metres."""

    cells: np.ndarray
    xy: np.ndarray
    cost: float
    length: float


def dark_path(
    grid: OccupancyGrid,
    start_xy: np.ndarray,
    goal_xy: np.ndarray,
    vhat: np.ndarray | None,
    alpha: float = DEFAULT_ALPHA,
) -> DarkPath:
    """The covert path from start to goal (α = 0: the shortest path; then vhat may be None)."""
    vh = _check_alpha_vhat(grid, vhat, alpha)
    s = _free_cell(grid, start_xy, "start")
    dist = covert_path_transform(grid, goal_xy, vhat, alpha) / grid.resolution
    if not np.isfinite(dist[s[0], s[1]]):
        raise MapError("the goal cannot be reached from the start (separate free regions)")
    cells = _descend(grid.occupied, vh, float(alpha), dist, int(s[0]), int(s[1]), _NEIGHBOURS)
    xy = grid.cell_to_world(cells)
    length = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0
    return DarkPath(cells, xy, float(dist[s[0], s[1]] * grid.resolution), length)


def mean_distance_to_path(points_xy: np.ndarray, path_xy: np.ndarray) -> float:
    """Mean over the points of the distance to the nearest point of the polyline path_xy."""
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    path = np.asarray(path_xy, dtype=float).reshape(-1, 2)
    if len(pts) == 0 or len(path) == 0:
        raise ValueError("mean_distance_to_path needs at least one point and one path vertex")
    if len(path) == 1:
        return float(np.hypot(*(pts - path[0]).T).mean())
    a = path[:-1]
    ab = path[1:] - a
    n2 = np.maximum((ab**2).sum(axis=1), 1e-18)
    best = np.full(len(pts), np.inf)
    for lo in range(0, len(pts), 512):
        p = pts[lo : lo + 512, None, :]
        t = np.clip(((p - a) * ab).sum(axis=2) / n2, 0.0, 1.0)
        d = np.hypot(*(p - (a + t[..., None] * ab)).transpose(2, 0, 1))
        best[lo : lo + 512] = d.min(axis=1)
    return float(best.mean())


def path_conformity(
    track_xy: np.ndarray,
    dark_xy: np.ndarray,
    shortest_xy: np.ndarray,
    min_separation: float = 0.5,
) -> float:
    """How much closer a track stays to its dark path than to its shortest path.

    conformity = clip((d_S - d_D) / sep, -1, 1), with d_D and d_S the track's mean distance to
    the dark and the shortest path and sep the mean distance between the two paths (averaged
    both ways): about +1 on the dark path, about -1 on the shortest path, 0 midway. NaN (missing) when the
    two paths lie within ``min_separation`` metres of each other: then the track's route says
    nothing about covertness.
    """
    sep = 0.5 * (mean_distance_to_path(dark_xy, shortest_xy) + mean_distance_to_path(shortest_xy, dark_xy))
    if sep < min_separation:
        return float("nan")
    d_dark = mean_distance_to_path(track_xy, dark_xy)
    d_short = mean_distance_to_path(track_xy, shortest_xy)
    return float(np.clip((d_short - d_dark) / sep, -1.0, 1.0))
