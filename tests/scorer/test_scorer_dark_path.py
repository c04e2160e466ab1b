"""The covert path transform and the conformity metric."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from darkpath.scorer.dark_path import covert_path_transform, dark_path, path_conformity
from darkpath.scorer.grid import MapError, OccupancyGrid
from tests.scorer.scorer_fixtures import GOAL, START, hall_vhat, hall_with_corridor


def scipy_shortest(occ: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Independent shortest path (8 neighbours, no corner cutting) with scipy's Dijkstra."""
    rows, cols = occ.shape
    src, dst, w = [], [], []
    for r in range(rows):
        for c in range(cols):
            if occ[r, c]:
                continue
            for dr, dc in [(0, 1), (1, 0), (1, 1), (1, -1)]:
                nr, nc = r + dr, c + dc
                if not (0 <= nr < rows and 0 <= nc < cols) or occ[nr, nc]:
                    continue
                if dr and dc and (occ[r + dr, c] or occ[r, c + dc]):
                    continue
                src.append(r * cols + c)
                dst.append(nr * cols + nc)
                w.append(np.hypot(dr, dc))
    g = coo_matrix((w, (src, dst)), shape=(rows * cols,) * 2).tocsr()
    d = dijkstra(g, directed=False, indices=start[0] * cols + start[1])
    return float(d[goal[0] * cols + goal[1]])


def test_alpha_zero_is_the_shortest_path():
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(12):
        occ = rng.random((18, 22)) < 0.25
        free = np.argwhere(~occ)
        a, b = free[rng.choice(len(free), 2, replace=False)]
        grid = OccupancyGrid(occ, 0.5)
        want = scipy_shortest(occ, tuple(a), tuple(b))
        sa, sb = grid.cell_to_world(a), grid.cell_to_world(b)
        if not np.isfinite(want):
            with pytest.raises(MapError, match="cannot be reached"):
                dark_path(grid, sa, sb, None, 0.0)
            continue
        p = dark_path(grid, sa, sb, None, 0.0)
        assert p.length == pytest.approx(want * 0.5)
        assert p.cost == pytest.approx(want * 0.5)
        assert tuple(p.cells[0]) == tuple(a) and tuple(p.cells[-1]) == tuple(b)
        assert not occ[p.cells[:, 0], p.cells[:, 1]].any()
        assert (np.abs(np.diff(p.cells, axis=0)) <= 1).all()
        checked += 1
    assert checked >= 6


def test_dark_path_takes_the_hidden_corridor():
    grid = hall_with_corridor()
    vhat = hall_vhat(grid)
    short = dark_path(grid, START, GOAL, vhat, 0.0)
    dark = dark_path(grid, START, GOAL, vhat, 6.0)
    assert dark.length > short.length
    mean_v = lambda p: float(np.mean(vhat[p.cells[:, 0], p.cells[:, 1]]))  # noqa: E731
    assert mean_v(dark) < 0.5 * mean_v(short)
    assert (dark.cells[:, 0] >= 30).mean() > 0.6  # mostly in the corridor
    assert path_conformity(dark.xy, dark.xy, short.xy) > 0.9
    assert path_conformity(short.xy, dark.xy, short.xy) < -0.9
    hugging = dark.xy + np.array([0.0, -0.1])  # a track 10 cm off the dark path
    assert path_conformity(hugging, dark.xy, short.xy) > 0.8
    between = 0.5 * (dark.xy[np.linspace(0, len(dark.xy) - 1, 50).astype(int)]
                     + short.xy[np.linspace(0, len(short.xy) - 1, 50).astype(int)])  # fmt: skip
    assert abs(path_conformity(between, dark.xy, short.xy)) < 0.5


def test_conformity_missing_when_paths_coincide():
    grid = OccupancyGrid(np.zeros((20, 20), dtype=bool), 0.25)
    vhat = hall_vhat(grid)  # open room: every cell sees every cell, V̂ = 1 everywhere
    a, b = np.array([0.5, 0.5]), np.array([4.5, 4.5])
    dark = dark_path(grid, a, b, vhat, 4.0)
    short = dark_path(grid, a, b, vhat, 0.0)
    assert np.isnan(path_conformity(dark.xy, dark.xy, short.xy))


def test_transform_errors_and_unreachable():
    occ = np.zeros((10, 10), dtype=bool)
    occ[:, 5] = True
    grid = OccupancyGrid(occ, 1.0)
    dist = covert_path_transform(grid, np.array([1.5, 1.5]), None, 0.0)
    assert np.isinf(dist[0, 8]) and dist[1, 1] == 0.0
    with pytest.raises(MapError, match="obstacle"):
        dark_path(grid, np.array([5.5, 1.5]), np.array([1.5, 1.5]), None, 0.0)
    with pytest.raises(MapError, match="outside"):
        dark_path(grid, np.array([50.0, 1.5]), np.array([1.5, 1.5]), None, 0.0)
    with pytest.raises(ValueError, match="vhat"):
        dark_path(grid, np.array([0.5, 1.5]), np.array([1.5, 1.5]), None, 2.0)
