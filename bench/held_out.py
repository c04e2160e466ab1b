"""The default prior on a behaviour family it was never chosen or fitted on (sim.social), the
way a new user would score: `darkpath score --map M.yaml --tracks F.csv`, no site, no
calibration. Per map (arena, office) and scenario (``speed``: the hider slower and longer;
``matched``: overt walkers as slow as the hider), N covert and N overt runs go into one
tracks CSV (run k's times shifted by k·10000 s, so that each run's guard is only on site in
its own run; guards ``role=guard``), then the command's covert scores give the ROC AUC;
single cues' AUC (higher = covert) are printed beside it for reference. The tracks CSV writer
(run_rows, track_rows, write_tracks, save_scene) and the scoring (score_runs) serve
bench/held_out_family4.py and bench/real_walkers.py too.

    python bench/held_out.py --out /tmp/held --n 10 --seed 0
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from darkpath.scorer.experiment import roc_auc
from darkpath.scorer.grid import OccupancyGrid, save_map
from darkpath.sim.sites import site_by_name
from darkpath.sim.social import SCENARIOS, _Floor, simulate_social

CUES = ("slow_fraction", "duration_s", "moving_speed", "mean_sentry_proximity",
        "mean_general_visibility", "time_in_view_fraction", "gaze_contingency",
        "sight_contingency", "cover_stop_share", "cover_fraction", "watched_stop_contrast")
SITES = {"arena": ("arena", 0, 240.0), "office": ("office", 5, 500.0)}
RUN_SHIFT_S = 10000.0  # run k's times shifted by k·RUN_SHIFT_S: its guard on site in it only
EVERY = 2  # every second sample of a simulated run: 5 Hz, as the project's tracks

Row = list[object]


def _row(t: float, track_id: int, xy: np.ndarray, role: str = "") -> Row:
    return [f"{t:.2f}", track_id, f"{xy[0]:.3f}", f"{xy[1]:.3f}", role]


def run_rows(k: int, t: np.ndarray, guard_id: int, guard: np.ndarray,
             people: Sequence[tuple[int, np.ndarray]]) -> list[Row]:
    """Tracks CSV rows of simulated run ``k`` (times ``t`` (N,) s, positions (N, 2) m, NaN
    where absent): at every EVERY-th sample the guard's row (role guard), then each person's
    (track id, positions) where present; times shifted by k·RUN_SHIFT_S."""
    t0 = RUN_SHIFT_S * k
    rows = []
    for j in range(0, len(t), EVERY):
        rows.append(_row(t0 + t[j], guard_id, guard[j], "guard"))
        rows += [_row(t0 + t[j], pid, xy[j]) for pid, xy in people if np.isfinite(xy[j, 0])]
    return rows


def track_rows(track_id: int, t: np.ndarray, xy: np.ndarray) -> list[Row]:
    """Tracks CSV rows of one person's track: times ``t`` (N,) s as they are, ``xy`` (N, 2) m."""
    return [_row(ti, track_id, p) for ti, p in zip(t, xy, strict=True)]


def write_tracks(path: Path, rows: Iterable[Row]) -> Path:
    """The tracks CSV `darkpath score --tracks` reads: t, track_id, x, y, role."""
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "track_id", "x", "y", "role"])
        w.writerows(rows)
    return path


def save_scene(d: Path, grid: OccupancyGrid, rows: Iterable[Row], labels: dict,
               indent: int | None = None) -> tuple[Path, Path]:
    """A scene folder as `darkpath score` and bench/lofo.py read it: map.yaml / map.pgm,
    tracks.csv and labels.json (track id -> label); the map's and the tracks' paths."""
    d.mkdir(parents=True, exist_ok=True)
    map_path = save_map(grid, d / "map.yaml")
    path = write_tracks(d / "tracks.csv", rows)
    (d / "labels.json").write_text(json.dumps(labels, indent=indent))
    return map_path, path


@dataclass
class Scored:
    """`darkpath score`'s rows, and of those with a covert score: is the track covert, and
    its score."""

    rows: list[dict]
    scored: list[dict]
    covert: np.ndarray
    score: np.ndarray

    @property
    def auc(self) -> float:
        return roc_auc(self.score, self.covert)

    @property
    def verdicts_right(self) -> float:
        return float(np.mean([(r["verdict"] == "covert") == yi
                              for r, yi in zip(self.scored, self.covert, strict=True)]))


def score_runs(map_path: Path, tracks: Path, covert_ids: Collection[int]) -> Scored:
    """`darkpath score --map M.yaml --tracks F.csv` as a new user runs it (no site, no
    calibration); ``covert_ids`` the covert tracks' ids."""
    res = subprocess.run([sys.executable, "-m", "darkpath", "score", "--map", str(map_path),
                          "--tracks", str(tracks)], capture_output=True, text=True,
                         env=os.environ.copy(), check=True)
    rows = json.loads(res.stdout)["tracks"]
    scored = [r for r in rows if r["covert_score"] is not None]
    return Scored(rows, scored, np.array([int(r["track_id"]) in covert_ids for r in scored]),
                  np.array([r["covert_score"] for r in scored]))


def write_runs(out: Path, site: str, scenario: str, n: int, seed: int
               ) -> tuple[Path, Path, dict[int, str]]:
    name, site_seed, max_s = SITES[site]
    st = site_by_name(name, site_seed)
    floor = _Floor(st.grid)
    labels: dict[int, str] = {}
    rows: list[Row] = []
    k = 0
    for i in range(n):
        for label in ("covert", "overt"):
            run = simulate_social(st.grid, label, scenario, seed * 1000 + i, max_s, floor)
            gid, sid = 2 * k + 1, 2 * k + 2
            rows += run_rows(k, run.t, gid, run.guard, [(sid, run.subject)])
            labels[sid] = label
            k += 1
    map_path, path = save_scene(out / f"{site}-{scenario}", st.grid, rows, labels)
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
            sc = score_runs(map_path, tracks, {t for t, lab in labels.items() if lab == "covert"})
            cues = []
            for c in CUES:
                x = np.array([np.nan if r["metrics"].get(c) is None else r["metrics"][c]
                              for r in sc.scored])
                ok = np.isfinite(x)
                cues.append(f"{c} {roc_auc(x[ok], sc.covert[ok]):.2f}")
            print(f"{site:<6} {scenario:<7} default prior AUC {sc.auc:.3f}, verdicts right "
                  f"{sc.verdicts_right:.2f} ({len(sc.scored)} of {len(sc.rows)} scored) | "
                  f"{', '.join(cues)}", flush=True)


if __name__ == "__main__":
    main()
