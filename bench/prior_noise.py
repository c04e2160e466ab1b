"""The default prior on held-out simulated runs with tracking-like position noise.

    python bench/prior_noise.py --runs /tmp/xf --sigma 0.05 --hz 5

Reads the run folders bench/cross_family.py made (<site>-<family>-seed<s>), samples the true
guard and intruder trajectories at --hz, adds Gaussian noise of --sigma metres to each
coordinate, and prints the ROC AUC of Calibration.default() per family (mean ± std over
seeds, min).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from darkpath.scorer.classifier import Calibration, feature_matrix
from darkpath.scorer.dark_path import normalised_visibility
from darkpath.scorer.experiment import roc_auc
from darkpath.scorer.grid import load_map
from darkpath.scorer.metrics import GuardTrack, MetricParams, track_metrics
from darkpath.scorer.offline import read_truth_csv
from darkpath.scorer.visibility import load_or_build_general_visibility


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", required=True)
    ap.add_argument("--sigma", type=float, default=0.05)
    ap.add_argument("--hz", type=float, default=5.0)
    ap.add_argument("--seeds", default="5,6,7,8,9")
    ap.add_argument("--site", default="arena")
    a = ap.parse_args()
    prior, p = Calibration.default(), MetricParams()
    rng = np.random.default_rng(0)
    root = Path(a.runs)
    for fam in ("plan", "dash"):
        aucs = []
        for s in (int(v) for v in a.seeds.split(",")):
            rows, labels = [], []
            for d in sorted((root / f"{a.site}-{fam}-seed{s}").glob("run*")):
                run = json.loads((d / "run.json").read_text())
                grid = load_map(d / "map.yaml")
                vh = normalised_visibility(load_or_build_general_visibility(grid, root / ".darkpath-cache"))
                truth = read_truth_csv(d / "truth.csv")
                step = max(1, round(float(run["fps"]) / a.hz))

                def noisy(i: int, truth=truth, step=step) -> tuple[np.ndarray, np.ndarray]:
                    t, xy = truth[i].t[::step], truth[i].xy[::step]
                    return t, xy + rng.normal(0.0, a.sigma, xy.shape)

                guard = GuardTrack(*noisy(run["guard_ids"][0]))
                rows.append(track_metrics(grid, *noisy(run["intruder_id"]), [guard], vh, p).to_dict())
                labels.append(run["label"] == "covert")
            x = feature_matrix(rows, prior.features)
            aucs.append(roc_auc(prior.logits(x), np.array(labels)))
        print(f"sigma {a.sigma} m, {a.hz} Hz, {fam}: prior AUC {np.mean(aucs):.3f} ± "
              f"{np.std(aucs):.3f} (min {np.min(aucs):.3f})")


if __name__ == "__main__":
    main()
