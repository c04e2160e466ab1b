"""Generalized and sentry visibility against independent oracles and crafted cases."""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.scorer.grid import MapError, OccupancyGrid
from darkpath.scorer.visibility import (
    general_visibility,
    general_visibility_bruteforce,
    line_of_sight,
    load_or_build_general_visibility,
    sentry_proximity,
    sentry_proximity_many,
    sentry_visibility,
)


def sat_sees(occ: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Independent oracle: the closed segment between centres against every closed obstacle
    square by the separating-axis test (axes x, y and the segment normal), in doubled integer
    coordinates, so that touching a corner counts as touching."""
    if occ[a] or occ[b]:
        return False
    rows, cols = occ.shape
    x0, y0 = 2 * a[1] + 1, 2 * a[0] + 1
    x1, y1 = 2 * b[1] + 1, 2 * b[0] + 1
    ob = np.argwhere(occ)
    # outside the map: a ring of squares around it
    ring = [(-1, c) for c in range(-1, cols + 1)] + [(rows, c) for c in range(-1, cols + 1)]
    ring += [(r, -1) for r in range(rows)] + [(r, cols) for r in range(rows)]
    sq = np.concatenate([ob.reshape(-1, 2), np.array(ring)]) if len(ob) else np.array(ring)
    lx, hx = 2 * sq[:, 1], 2 * sq[:, 1] + 2
    ly, hy = 2 * sq[:, 0], 2 * sq[:, 0] + 2
    box = (lx <= max(x0, x1)) & (hx >= min(x0, x1)) & (ly <= max(y0, y1)) & (hy >= min(y0, y1))
    nx, ny = y1 - y0, x0 - x1
    side = np.stack([nx * (cx - x0) + ny * (cy - y0) for cx in (lx, hx) for cy in (ly, hy)])
    separated = (side > 0).all(axis=0) | (side < 0).all(axis=0)
    return not bool((box & ~separated).any())


def oracle_map(occ: np.ndarray) -> np.ndarray:
    out = np.full(occ.shape, -1, dtype=np.int32)
    free = [tuple(p) for p in np.argwhere(~occ)]
    for a in free:
        out[a] = sum(sat_sees(occ, a, b) for b in free if b != a)
    return out


def random_map(rng: np.random.Generator, max_side: int = 14) -> np.ndarray:
    rows, cols = rng.integers(1, max_side, 2)
    occ = rng.random((rows, cols)) < rng.uniform(0.0, 0.5)
    if rng.random() < 0.5:  # a diagonal wall
        k = min(rows, cols)
        i = np.arange(k)
        occ[i, i if rng.random() < 0.5 else k - 1 - i] = True
    return occ


def test_line_of_sight_equals_separating_axis_oracle():
    rng = np.random.default_rng(1)
    for _ in range(40):
        occ = random_map(rng, 12)
        grid = OccupancyGrid(occ, 0.1)
        a = np.stack([rng.integers(0, occ.shape[0], 30), rng.integers(0, occ.shape[1], 30)], 1)
        b = np.stack([rng.integers(0, occ.shape[0], 30), rng.integers(0, occ.shape[1], 30)], 1)
        got = line_of_sight(grid, a, b)
        want = [sat_sees(occ, tuple(p), tuple(q)) for p, q in zip(a, b, strict=True)]
        assert got.tolist() == want
        assert np.array_equal(got, line_of_sight(grid, b, a))


def test_general_visibility_equals_oracles_cell_for_cell():
    rng = np.random.default_rng(2)
    for _ in range(25):
        occ = random_map(rng, 11)
        got = general_visibility(OccupancyGrid(occ, 0.1))
        assert np.array_equal(got, oracle_map(occ))
    for _ in range(60):
        occ = random_map(rng, 30)
        grid = OccupancyGrid(occ, 0.1)
        assert np.array_equal(general_visibility(grid), general_visibility_bruteforce(grid))


def test_rectangle_map_equals_bruteforce_and_is_symmetric():
    rng = np.random.default_rng(3)
    occ = np.zeros((48, 56), dtype=bool)
    for _ in range(8):
        r, c = rng.integers(0, 44), rng.integers(0, 50)
        occ[r : r + rng.integers(1, 6), c : c + rng.integers(1, 7)] = True
    grid = OccupancyGrid(occ, 0.1)
    vis = general_visibility(grid)
    assert np.array_equal(vis, general_visibility_bruteforce(grid))
    # symmetry: the pairwise relation behind the counts is symmetric
    free = np.argwhere(~occ)
    i, j = rng.integers(0, len(free), (2, 2000))
    assert np.array_equal(line_of_sight(grid, free[i], free[j]), line_of_sight(grid, free[j], free[i]))
    assert (vis[occ] == -1).all() and (vis[~occ] >= 0).all()


def test_no_seeing_through_a_diagonal_wall():
    occ = np.zeros((8, 8), dtype=bool)
    i = np.arange(8)
    occ[i, 7 - i] = True  # a wall of corner-touching squares
    grid = OccupancyGrid(occ, 1.0)
    vis = general_visibility(grid)
    below = np.add.outer(i, i) < 7
    # each side sees only its own side: a triangle of 28 cells, minus itself
    assert (vis[below] <= 27).all()
    assert not line_of_sight(grid, np.array([[0, 0]]), np.array([[7, 7]]))[0]
    # diagonal neighbours with one shared orthogonal neighbour blocked do not see each other
    occ2 = np.zeros((3, 3), dtype=bool)
    occ2[0, 1] = True
    g2 = OccupancyGrid(occ2, 1.0)
    assert not line_of_sight(g2, np.array([[0, 0]]), np.array([[1, 1]]))[0]
    assert line_of_sight(g2, np.array([[1, 0]]), np.array([[2, 1]]))[0]


def test_open_map_everyone_sees_everyone():
    grid = OccupancyGrid(np.zeros((9, 13), dtype=bool), 0.5)
    assert (general_visibility(grid) == 9 * 13 - 1).all()


def test_no_free_cells_and_progress():
    grid = OccupancyGrid(np.ones((5, 5), dtype=bool), 0.5)
    assert (general_visibility(grid) == -1).all()
    seen: list[float] = []
    general_visibility(OccupancyGrid(np.zeros((60, 10), dtype=bool), 0.1), seen.append)
    assert seen[-1] == 1.0 and seen == sorted(seen)


def test_cache_keyed_by_digest(tmp_path):
    occ = np.zeros((12, 12), dtype=bool)
    occ[4:8, 5] = True
    grid = OccupancyGrid(occ, 0.1)
    a = load_or_build_general_visibility(grid, tmp_path)
    assert (tmp_path / f"genvis_{grid.digest()}.npy").is_file()
    assert np.array_equal(a, load_or_build_general_visibility(grid, tmp_path))
    occ2 = occ.copy()
    occ2[0, 0] = True
    b = load_or_build_general_visibility(OccupancyGrid(occ2, 0.1), tmp_path)
    assert b[0, 0] == -1 and len(list(tmp_path.glob("genvis_*.npy"))) == 2


def test_sentry_honours_field_of_view():
    grid = OccupancyGrid(np.zeros((21, 21), dtype=bool), 1.0)
    pos = np.array([10.5, 10.5])  # centre of cell (10, 10)
    seen = sentry_visibility(grid, pos, heading=0.0)  # facing +x, ±90°
    assert seen[:, 10:].all() and not seen[:, :10].any()
    seen = sentry_visibility(grid, pos, heading=np.pi / 2, fov=np.pi / 2)  # facing +y, ±45°
    r, c = np.nonzero(seen)
    dy, dx = r - 10, c - 10
    assert (np.abs(dx) <= dy).all()
    assert seen[20, 0] and seen[20, 20] and seen[15, 10] and not seen[15, 4]
    ranged = sentry_visibility(grid, pos, heading=0.0, max_range=3.0)
    r, c = np.nonzero(ranged)
    assert ((r - 10) ** 2 + (c - 10) ** 2 <= 9).all() and ranged[10, 13] and not ranged[10, 14]


def test_sentry_honours_obstacles_and_matches_line_of_sight():
    occ = np.zeros((20, 20), dtype=bool)
    occ[5:15, 12] = True  # a wall in front of the guard
    grid = OccupancyGrid(occ, 0.5)
    pos = grid.cell_to_world(np.array([10, 5]))
    seen = sentry_visibility(grid, pos, heading=0.0, fov=2 * np.pi)
    assert not seen[10, 15] and seen[10, 11] and seen[0, 15] and not seen[2, 15]
    assert not seen[occ].any()
    free = np.argwhere(~occ)
    los = line_of_sight(grid, np.repeat([[10, 5]], len(free), 0), free)
    assert np.array_equal(seen[free[:, 0], free[:, 1]], los)


def test_sentry_proximity_agrees_with_map_and_defines_proximity():
    rng = np.random.default_rng(4)
    occ = rng.random((30, 30)) < 0.15
    occ[15, 15] = False
    grid = OccupancyGrid(occ, 0.2)
    pos = np.array([3.1, 3.05])
    heading = 0.7
    seen = sentry_visibility(grid, pos, heading, max_range=4.0)
    pts = rng.uniform(0.0, 6.0, (500, 2))
    vis, prox = sentry_proximity(grid, pos, heading, pts, max_range=4.0, d_max=5.0)
    cells = grid.world_to_cell(pts)
    assert np.array_equal(vis, seen[cells[:, 0], cells[:, 1]])
    d = np.hypot(*(pts - pos).T)
    assert np.allclose(prox[vis], np.clip(1 - d[vis] / 5.0, 0, 1))
    assert (prox[~vis] == 0).all() and vis.any() and (~vis).any()
    # several guards: visible to any, largest proximity
    pos2, head2 = np.array([3.0, 3.0]), 0.7 + np.pi
    v2, p2 = sentry_proximity(grid, pos2, head2, pts, max_range=4.0, d_max=5.0)
    va, pa = sentry_proximity_many(
        grid, np.stack([pos, pos2]), np.array([heading, head2]), pts, max_range=4.0, d_max=5.0
    )
    assert np.array_equal(va, vis | v2) and np.allclose(pa, np.maximum(prox, p2))


def test_sentry_bad_input_clear_errors():
    occ = np.zeros((10, 10), dtype=bool)
    occ[2, 2] = True
    grid = OccupancyGrid(occ, 1.0)
    with pytest.raises(MapError, match="obstacle"):
        sentry_visibility(grid, np.array([2.5, 2.5]), 0.0)
    with pytest.raises(MapError, match="outside the map"):
        sentry_visibility(grid, np.array([-1.0, 2.5]), 0.0)
    with pytest.raises(MapError, match="outside the map"):
        sentry_proximity(grid, np.array([5.5, 5.5]), 0.0, np.array([[5.0, 50.0]]))
    with pytest.raises(ValueError, match="field of view"):
        sentry_visibility(grid, np.array([5.5, 5.5]), 0.0, fov=0.0)
    with pytest.raises(MapError, match="outside"):
        line_of_sight(grid, np.array([[0, 0]]), np.array([[10, 0]]))
    with pytest.raises(ValueError, match="integer"):
        line_of_sight(grid, np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]))
