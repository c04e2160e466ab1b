"""Benchmark: darkpath's generalized visibility map vs python-tcod and a brute-force oracle.

    python bench/visibility.py [--quick]

In one run: (1) 200x200, ~20% obstacles (15 random rectangles): darkpath's exact map against
python-tcod's compute_fov (FOV_SYMMETRIC_SHADOWCAST) called once per free cell (the anchor;
not exact: its walls are diamonds, so counts differ); (2) a smaller map: darkpath against the
brute-force exact line-of-sight oracle on every pair (must be equal, cell for cell); (3)
400x400 timing; (4) sentry visibility for one guard on 200x200. Prints the ratios.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from darkpath.scorer.grid import OccupancyGrid
from darkpath.scorer.visibility import general_visibility, general_visibility_bruteforce, sentry_visibility


def rect_map(n: int, rects: int, frac: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    while True:
        occ = np.zeros((n, n), dtype=bool)
        for _ in range(rects):
            h, w = rng.integers(n // 20, n // 4, 2)
            r, c = rng.integers(0, n - h), rng.integers(0, n - w)
            occ[r : r + h, c : c + w] = True
        if abs(occ.mean() - frac) < 0.02:
            return occ


def tcod_loop(occ: np.ndarray) -> tuple[np.ndarray, float]:
    import tcod.map

    transparency = ~occ
    out = np.full(occ.shape, -1, dtype=np.int64)
    t0 = time.perf_counter()
    for r, c in np.argwhere(~occ):
        fov = tcod.map.compute_fov(
            transparency, (int(r), int(c)), radius=0, light_walls=False,
            algorithm=tcod.constants.FOV_SYMMETRIC_SHADOWCAST,
        )  # fmt: skip
        out[r, c] = int(np.count_nonzero(fov & transparency)) - 1
    return out, time.perf_counter() - t0


def timed(fn, *a):
    t0 = time.perf_counter()
    res = fn(*a)
    return res, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the 400x400 map")
    args = ap.parse_args()
    general_visibility(OccupancyGrid(np.zeros((8, 8), bool), 1.0))  # compile / load the cache
    general_visibility_bruteforce(OccupancyGrid(np.zeros((8, 8), bool), 1.0))

    occ = rect_map(200, 15, 0.2, seed=1)
    grid = OccupancyGrid(occ, 0.05)
    print(f"200x200 map: {occ.mean():.1%} obstacles, {int((~occ).sum())} free cells")
    ours, t_ours = timed(general_visibility, grid)
    tc, t_tcod = tcod_loop(occ)
    free = ~occ
    agree = float(np.mean(np.abs(ours[free] - tc[free]) <= 0.02 * np.maximum(ours[free], 1)))
    print(f"  darkpath general_visibility   {t_ours:8.3f} s")
    print(f"  tcod compute_fov per cell     {t_tcod:8.3f} s   (anchor)")
    print(f"  speed-up vs tcod              {t_tcod / t_ours:8.1f} x")
    print(f"  tcod counts within 2% of exact on {agree:.1%} of cells (tcod is not exact)")

    small = rect_map(70, 8, 0.2, seed=2)
    sg = OccupancyGrid(small, 0.05)
    ours_s, t_s = timed(general_visibility, sg)
    oracle, t_o = timed(general_visibility_bruteforce, sg)
    print(f"70x70 map ({int((~small).sum())} free): darkpath {t_s:.4f} s, "
          f"brute-force oracle {t_o:.3f} s, ratio {t_o / t_s:.0f} x, "
          f"equal cell for cell: {np.array_equal(ours_s, oracle)}")  # fmt: skip

    if not args.quick:
        big = rect_map(400, 15, 0.2, seed=3)
        _, t_big = timed(general_visibility, OccupancyGrid(big, 0.05))
        print(f"400x400 map ({big.mean():.1%} obstacles): darkpath {t_big:.2f} s (target < 20 s)")

    free_cells = np.argwhere(free)
    rng = np.random.default_rng(0)
    picks = free_cells[rng.choice(len(free_cells), 200, replace=False)]
    sentry_visibility(grid, grid.cell_to_world(picks[0]), 0.0)
    t0 = time.perf_counter()
    for k, rc in enumerate(picks):
        sentry_visibility(grid, grid.cell_to_world(rc), 0.03 * k)
    t_sentry = (time.perf_counter() - t0) / len(picks)
    print(f"sentry_visibility, one guard on 200x200: {1e3 * t_sentry:.3f} ms (target < 2 ms)")


if __name__ == "__main__":
    main()
