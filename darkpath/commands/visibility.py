"""`darkpath visibility build --map M [--cache DIR]`: precompute the generalized visibility map
(PAPER.md §4) into the cache, keyed by the map's content."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from darkpath.common import CommandError, print_json


def add_parser(sub) -> None:
    p = sub.add_parser("visibility", help="generalized visibility map (build the cache)")
    vsub = p.add_subparsers(dest="visibility_command", required=True)
    b = vsub.add_parser("build", help="compute and cache the generalized visibility map")
    b.add_argument("--map", type=Path, required=True, help="ROS map_server YAML")
    b.add_argument("--cache", type=Path, help="cache folder (default: .darkpath-cache beside map)")
    b.add_argument("--force", action="store_true", help="rebuild even if cached")
    b.set_defaults(func=run)
    p.set_defaults(func=run)


class _Bar:
    def __init__(self) -> None:
        self.start = time.monotonic()

    def __call__(self, frac: float) -> None:
        n = int(30 * frac)
        el = time.monotonic() - self.start
        print(f"\r[{'#' * n}{'.' * (30 - n)}] {100 * frac:5.1f}% {el:6.1f} s",
              end="", file=sys.stderr, flush=True)  # fmt: skip
        if frac >= 1.0:
            print(file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from darkpath.scorer.grid import MapError, load_map
    from darkpath.scorer.visibility import load_or_build_general_visibility

    try:
        grid = load_map(args.map)
    except MapError as exc:
        raise CommandError(str(exc)) from None
    if not grid.free.any():
        raise CommandError(f"{args.map}: the map has no free cells")
    cache = args.cache or args.map.parent / ".darkpath-cache"
    path = cache / f"genvis_{grid.digest()}.npy"
    if args.force and path.exists():
        path.unlink()
    t0 = time.monotonic()
    vis = load_or_build_general_visibility(grid, cache, _Bar())
    free = vis[vis >= 0]
    print_json(
        {
            "map": str(args.map),
            "cache_file": str(path),
            "shape": list(grid.shape),
            "free_cells": int(free.size),
            "max_visible": int(free.max()),
            "mean_visible": float(np.mean(free)),
            "seconds": round(time.monotonic() - t0, 3),
        }
    )
    return 0
