"""The default prior against real people: ETH / UCY pedestrians (../shared/data/eth_ucy, world
metres from obsmat.txt, 2.5 Hz) as overt tracks, simulated guards and hiders on the same floor,
scored as a new user would: `darkpath score --map M.yaml --tracks F.csv`, no site, no
calibration.

Per scene the floor is the ground people walked on: a cell is free when it lies within
--walk-m of a real trajectory point (the largest connected free region is kept), everything
else an obstacle (buildings, benches, parked things: where nobody walked). On it: --runs
sim.social runs (its guard on a patrol loop, a covert hider hopping between dark covers); each
real walker of at least --min-s is placed in one of those runs (round robin, at a random time
while the guard is on his beat), run k's times shifted by k·10000 s so that each guard is only
on site in his own run. Prints per scene the default prior's ROC AUC (hiders against real
walkers), its false alarms (real walkers with verdict covert) and its hits; writes each scene
as bench/held_out.py does (map.yaml, tracks.csv, labels.json), so bench/lofo.py can read them.

    python bench/real_walkers.py --out /tmp/real --seed 0
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.ndimage import distance_transform_edt, label

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.held_out import RUN_SHIFT_S, Row, run_rows, save_scene, score_runs, track_rows
from darkpath.scorer.grid import OccupancyGrid
from darkpath.sim.social import _Floor, simulate_social

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "eth_ucy"
# scene -> video frames per annotation step of 0.4 s (SOURCES.txt)
SCENES = {"seq_eth": 6, "seq_hotel": 10, "zara01": 10, "zara02": 10}
RESOLUTION = 0.1


def read_walkers(scene: str) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Pedestrian id -> (t (N,) s, xy (N, 2) m) from obsmat.txt (frame id x z y vx vz vy)."""
    a = np.loadtxt(DATA / scene / "obsmat.txt")
    t = a[:, 0] / SCENES[scene] * 0.4
    out = {}
    for pid in np.unique(a[:, 1]).astype(int):
        k = a[:, 1] == pid
        order = np.argsort(t[k])
        out[pid] = (t[k][order], a[k][order][:, [2, 4]])
    return out


def walked_floor(walkers: dict, walk_m: float) -> OccupancyGrid:
    """Free where someone walked within walk_m (module docstring), one connected region."""
    pts = np.vstack([xy for _, xy in walkers.values()])
    lo = pts.min(axis=0) - walk_m - 0.5
    hi = pts.max(axis=0) + walk_m + 0.5
    shape = tuple(np.ceil((hi - lo)[::-1] / RESOLUTION).astype(int))
    walked = np.zeros(shape, bool)
    cells = np.floor((pts - lo) / RESOLUTION).astype(int)
    walked[cells[:, 1], cells[:, 0]] = True
    free = distance_transform_edt(~walked) * RESOLUTION <= walk_m
    regions, n = label(free)
    if n > 1:
        free = regions == 1 + int(np.argmax(np.bincount(regions.ravel())[1:]))
    return OccupancyGrid(~free, RESOLUTION, (float(lo[0]), float(lo[1])))


def write_scene(out: Path, scene: str, runs: int, seed: int, min_s: float, walk_m: float,
                max_s: float) -> tuple[Path, Path, dict]:
    walkers = {k: v for k, v in read_walkers(scene).items() if v[0][-1] - v[0][0] >= min_s}
    grid = walked_floor(walkers, walk_m)
    floor = _Floor(grid)
    rng = np.random.default_rng(seed)
    sims = [simulate_social(grid, "covert", "matched", seed * 1000 + i, max_s, floor)
            for i in range(runs)]
    labels: dict[int, str] = {}
    rows: list[Row] = []
    next_id = 1
    for k, run in enumerate(sims):
        rows += run_rows(k, run.t, next_id, run.guard, [(next_id + 1, run.subject)])
        labels[next_id + 1] = "covert"
        next_id += 2
    for j, (tw, xy) in enumerate(walkers.values()):
        k = j % runs
        span = sims[k].t[-1] - (tw[-1] - tw[0]) - 2.0
        start = RUN_SHIFT_S * k + 2.0 + rng.uniform(0.0, max(span - 2.0, 0.0))
        rows += track_rows(next_id, tw - tw[0] + start, xy)
        labels[next_id] = "overt"
        next_id += 1
    map_path, path = save_scene(out / scene, grid, rows, labels)
    return map_path, path, labels


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--runs", type=int, default=8, help="simulated guard + hider runs per scene")
    ap.add_argument("--min-s", type=float, default=6.0, help="shortest real walker kept, s")
    ap.add_argument("--walk-m", type=float, default=1.5, help="free floor around real paths, m")
    ap.add_argument("--max-s", type=float, default=180.0, help="longest simulated run, s")
    ap.add_argument("--scenes", default=",".join(SCENES))
    a = ap.parse_args()
    if not DATA.is_dir():
        sys.exit(f"{DATA} is absent: this bench needs ../shared/data/eth_ucy")
    for scene in a.scenes.split(","):
        map_path, tracks, labels = write_scene(a.out, scene, a.runs, a.seed, a.min_s, a.walk_m,
                                               a.max_s)
        sc = score_runs(map_path, tracks, {t for t, lab in labels.items() if lab == "covert"})
        y = sc.covert
        alarm = np.array([r["verdict"] == "covert" for r in sc.scored])
        print(f"{scene:<9} default prior AUC {sc.auc:.3f}; false alarms on real walkers "
              f"{alarm[~y].mean():.3f} ({alarm[~y].sum()} of {(~y).sum()}), hiders caught "
              f"{alarm[y].mean():.2f} ({alarm[y].sum()} of {y.sum()})", flush=True)


if __name__ == "__main__":
    main()
