"""The covert score's features, model and default prior, chosen by the cross-family protocol.

1. On the selection seeds: every subset (1-4) of a shortlist of hiding cues with the unit model
   (scorer.classifier: every cue weighted by its covert direction, one scale fitted), scored by
   the worse direction's mean cross-family AUC (calibrate on one behaviour family, score the
   other, per seed); the best are printed, the first is the choice.
2. On held-out seeds: that choice's cross-family AUC (mean ± std, min, per seed).
3. A prior: the choice fitted on both families of the selection seeds together, its AUC on
   each family of the held-out seeds (bench/prior.py fits the shipped one, with sim.social).

    python bench/cross_family.py --out /tmp/xf --select 0,1,2,3,4,10,11,12,13,14 --test 5,6,7,8,9

Runs are simulated (no rendering) under --out when absent and reused when present.
``--features default`` (or a comma-separated list) skips step 1 and checks that set (with
scorer.classifier.CUE_WEIGHT, as the unit model weights it).
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np

from darkpath.commands.experiment import family_sets
from darkpath.scorer.classifier import DEFAULT_FEATURES, DEFAULT_L2, calibrate, feature_matrix
from darkpath.scorer.experiment import _labels, cross_family, roc_auc

SHORTLIST = ("cover_stop_fraction", "open_stop_fraction", "cover_fraction",
             "watched_stop_contrast", "gaze_contingency", "mean_visibility_quantile",
             "relative_exposure", "stops_per_min", "slow_fraction", "hidden_stop_fraction")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--select", default="0,1,2,3,4")
    ap.add_argument("--test", default="5,6,7,8,9")
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--site", default="arena")
    ap.add_argument("--features", default="", help="'default' or cue,cue,...: no search")
    a = ap.parse_args()
    sel = tuple(int(s) for s in a.select.split(","))
    test = tuple(int(s) for s in a.test.split(","))
    sets = family_sets(a.out, ("plan", "dash"), sel, a.n, a.site)
    l2 = DEFAULT_L2
    if a.features:
        feats = DEFAULT_FEATURES if a.features == "default" else tuple(a.features.split(","))
        res = cross_family(sets, feats, l2)
        print(f"selection seeds {sel}: {feats}: "
              + ", ".join(f"{d} {s['mean']:.3f} ± {s['std']:.3f}" for d, s in res.summary().items()))
    else:
        trials = []
        for k in range(1, 5):
            for sub in itertools.combinations(SHORTLIST, k):
                trials.append((cross_family(sets, sub, l2).worst_mean, sub))
        trials.sort(key=lambda r: -r[0])
        for worst, sub in trials[:8]:
            print(f"selection seeds {sel}: worst-direction mean AUC {worst:.3f}  {sub}")
        feats = trials[0][1]
    held = family_sets(a.out, ("plan", "dash"), test, a.n, a.site)
    res = cross_family(held, feats, l2)
    for d, s in res.summary().items():
        per = " ".join(f"{v:.3f}" for v in res.auc[d])
        print(f"held-out seeds {test}: {d:<11} AUC {s['mean']:.3f} ± {s['std']:.3f} "
              f"(min {s['min']:.3f}; {per})")
    pooled = [r for v in sets.values() for r in v]
    prior = calibrate(feature_matrix([r.metrics for r in pooled], feats), _labels(pooled), feats, l2)
    print("prior:", prior.to_json().replace("\n", " "))
    prior.save(Path(a.out) / "prior.json")
    for fam in ("plan", "dash"):
        aucs = []
        for seed in test:
            runs = held[(fam, seed)]
            aucs.append(roc_auc(prior.logits(feature_matrix([r.metrics for r in runs], feats)),
                                _labels(runs)))
        print(f"prior on held-out {fam}: AUC {np.mean(aucs):.3f} ± {np.std(aucs):.3f} "
              f"(min {np.min(aucs):.3f})")


if __name__ == "__main__":
    main()
