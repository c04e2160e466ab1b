"""The default prior on a behaviour family it was never chosen or fitted on (sim.social), the
way a new user would score: `darkpath score --map M.yaml --tracks F.csv`, no site, no
calibration. Per map (arena, office) and scenario (``speed``: the hider slower and longer;
``matched``: overt walkers as slow as the hider), N covert and N overt runs go into one
tracks CSV (run k's times shifted by k·10000 s, so that each run's guard is only on site in
its own run; guards ``role=guard``), then the command's covert scores give the ROC AUC;
single cues' AUC (higher = covert) are printed beside it for reference.

    python bench/held_out.py --out /tmp/held --n 10 --seed 0
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from darkpath.scorer.experiment import roc_auc
from darkpath.scorer.grid import save_map
from darkpath.sim.sites import site_by_name
from darkpath.sim.social import SCENARIOS, _Floor, simulate_social

CUES = ("slow_fraction", "duration_s", "moving_speed", "mean_sentry_proximity",
        "mean_general_visibility", "time_in_view_fraction", "gaze_contingency",
        "sight_contingency", "cover_stop_share", "cover_fraction", "watched_stop_contrast")
SITES = {"arena": ("arena", 0, 240.0), "office": ("office", 5, 500.0)}


def write_runs(out: Path, site: str, scenario: str, n: int, seed: int) -> tuple[Path, Path, dict]:
    name, site_seed, max_s = SITES[site]
    st = site_by_name(name, site_seed)
    d = out / f"{site}-{scenario}"
    d.mkdir(parents=True, exist_ok=True)
    map_path = save_map(st.grid, d / "map.yaml")
    floor = _Floor(st.grid)
    labels = {}
    path = d / "tracks.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "track_id", "x", "y", "role"])
        k = 0
        for i in range(n):
            for label in ("covert", "overt"):
                run = simulate_social(st.grid, label, scenario, seed * 1000 + i, max_s, floor)
                t0 = 10000.0 * k
                gid, sid = 2 * k + 1, 2 * k + 2
                every = 2  # 5 Hz, as the project's tracks
                for j in range(0, len(run.t), every):
                    w.writerow([f"{t0 + run.t[j]:.2f}", gid, f"{run.guard[j, 0]:.3f}",
                                f"{run.guard[j, 1]:.3f}", "guard"])
                    if np.isfinite(run.subject[j, 0]):
                        w.writerow([f"{t0 + run.t[j]:.2f}", sid, f"{run.subject[j, 0]:.3f}",
                                    f"{run.subject[j, 1]:.3f}", ""])
                labels[sid] = label
                k += 1
    (d / "labels.json").write_text(json.dumps(labels))
    return map_path, path, labels


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--n", type=int, default=10, help="covert and overt runs each per scenario")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reuse", action="store_true",
                    help="score the scenes already under --out (the same runs: simulation is seeded)")
    a = ap.parse_args()
    for site in SITES:
        for scenario in SCENARIOS:
            d = a.out / f"{site}-{scenario}"
            if a.reuse and (d / "labels.json").is_file():
                map_path, tracks = d / "map.yaml", d / "tracks.csv"
                labels = {int(k): v for k, v in json.loads((d / "labels.json").read_text()).items()}
            else:
                map_path, tracks, labels = write_runs(a.out, site, scenario, a.n, a.seed)
            res = subprocess.run([sys.executable, "-m", "darkpath", "score", "--map", str(map_path),
                                  "--tracks", str(tracks)], capture_output=True, text=True,
                                 env=os.environ.copy(), check=True)
            rows = json.loads(res.stdout)["tracks"]
            scored = [r for r in rows if r["covert_score"] is not None]
            y = np.array([labels[r["track_id"]] == "covert" for r in scored])
            s = np.array([r["covert_score"] for r in scored])
            right = np.mean([(r["verdict"] == "covert") == yi for r, yi in zip(scored, y, strict=True)])
            cues = []
            for c in CUES:
                x = np.array([np.nan if r["metrics"].get(c) is None else r["metrics"][c] for r in scored])
                ok = np.isfinite(x)
                cues.append(f"{c} {roc_auc(x[ok], y[ok]):.2f}")
            print(f"{site:<6} {scenario:<7} default prior AUC {roc_auc(s, y):.3f}, verdicts right "
                  f"{right:.2f} ({len(scored)} of {len(rows)} scored) | {', '.join(cues)}",
                  flush=True)


if __name__ == "__main__":
    main()
