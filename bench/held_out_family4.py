"""The default prior on a fourth behaviour family written blind (sim.patrol_world), scored once
the way a new user would: `darkpath score --map M.yaml --tracks F.csv`, no site, no
calibration. Per map (arena, office) and scenario (``speed``: the covert slower overall;
``matched``: overt people as slow as the covert, with as many stops), N covert and N overt runs
go into one tracks CSV (run k's times shifted by k·10000 s, so that each run's guard is only on
site in its own run; guards ``role=guard``; 5 Hz), every person of an overt group a track of its
own (labelled overt). Beside the tracks: map.yaml / map.pgm and labels.json (track id -> label,
kind). ``--write-only`` writes the files and prints each set's ground-truth time in the
guard's view (covert below overt by construction) without scoring; otherwise the command's
covert scores give the ROC AUC.

    python bench/held_out_family4.py --out /tmp/family4 --n 10 --seed 0 [--write-only]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.held_out import SITES, Row, run_rows, save_scene, score_runs
from darkpath.scorer.experiment import roc_auc
from darkpath.scorer.visibility import sentry_proximity_pairs
from darkpath.sim.patrol_world import FOV, SCENARIOS, World, simulate_patrol_world
from darkpath.sim.sites import site_by_name


def _in_view(grid, run, xy: np.ndarray) -> float:
    ok = np.isfinite(xy[:, 0])
    vis, _ = sentry_proximity_pairs(grid, run.guard[ok], run.guard_facing[ok], xy[ok], FOV)
    return float(vis.mean())


def write_runs(out: Path, site: str, scenario: str, n: int, seed: int
               ) -> tuple[Path, Path, dict[int, dict]]:
    """Writes <out>/<site>-<scenario>/{map.yaml, map.pgm, tracks.csv, labels.json}."""
    name, site_seed, max_s = SITES[site]
    st = site_by_name(name, site_seed)
    world = World(st.grid)
    labels: dict[int, dict] = {}
    rows: list[Row] = []
    next_id = 1
    for k, (i, label) in enumerate((i, lab) for i in range(n) for lab in ("covert", "overt")):
        run = simulate_patrol_world(st.grid, label, scenario, seed * 1000 + i, max_s, world)
        people = [run.subject] + [run.companions[:, c] for c in range(run.companions.shape[1])]
        gid, ids = next_id, list(range(next_id + 1, next_id + 1 + len(people)))
        next_id += 1 + len(people)
        rows += run_rows(k, run.t, gid, run.guard, list(zip(ids, people, strict=True)))
        for c, (pid, xy) in enumerate(zip(ids, people, strict=True)):
            labels[pid] = {"label": label, "kind": run.kind if c == 0 else "companion",
                           "run": k, "in_view": _in_view(st.grid, run, xy)}
    map_path, path = save_scene(out / f"{site}-{scenario}", st.grid, rows, labels, indent=1)
    return map_path, path, labels


def score(map_path: Path, tracks: Path, labels: dict[int, dict]) -> str:
    sc = score_runs(map_path, tracks, {t for t, v in labels.items() if v["label"] == "covert"})
    lone = np.array([labels[int(r["track_id"])]["kind"] != "companion" for r in sc.scored])
    return (f"default prior AUC {sc.auc:.3f} (one track per run: "
            f"{roc_auc(sc.score[lone], sc.covert[lone]):.3f}), verdicts right "
            f"{sc.verdicts_right:.2f} ({len(sc.scored)} of {len(sc.rows)} scored)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--n", type=int, default=10, help="covert and overt runs each per scenario")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--write-only", action="store_true",
                    help="write the tracks, maps and labels, do not score")
    a = ap.parse_args()
    for site in SITES:
        for scenario in SCENARIOS:
            map_path, tracks, labels = write_runs(a.out, site, scenario, a.n, a.seed)
            view = {lab: np.mean([v["in_view"] for v in labels.values() if v["label"] == lab])
                    for lab in ("covert", "overt")}
            line = (f"{site:<6} {scenario:<7} {len(labels)} tracks, ground-truth time in the "
                    f"guard's view covert {view['covert']:.3f} overt {view['overt']:.3f}")
            if not a.write_only:
                line += " | " + score(map_path, tracks, labels)
            print(line, flush=True)


if __name__ == "__main__":
    main()
