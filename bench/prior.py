"""The default prior (scorer.classifier.Calibration.default): DEFAULT_FEATURES with the unit
model fitted on plan and dash runs (arena, `bench/cross_family.py` folders) of the --fit seeds
and the social scenes (`bench/held_out.py` folders) of --fit-social pooled; then its ROC AUC
per family on groups it was not fitted on: plan and dash of the --test seeds, the social
scenes of --test-social, and real walkers against hiders (`bench/real_walkers.py` folders,
--real) with its false alarms on the real walkers (verdict covert).

    python bench/prior.py --runs /tmp/xf --fit 0,1,2,3,4,10,11,12,13,14 \\
        --test 5,6,7,8,9,15,16,17,18,19 --fit-social /tmp/held0,/tmp/held1 \\
        --test-social /tmp/held2 --real /tmp/real0
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bench.lofo import Group, cols, group, scored_groups
from darkpath.commands.experiment import family_sets
from darkpath.scorer.classifier import DEFAULT_FEATURES, DEFAULT_L2, Calibration, calibrate
from darkpath.scorer.experiment import roc_auc


def plan_dash(runs: str, seeds: tuple[int, ...]) -> dict[str, dict[str, Group]]:
    sets = family_sets(runs, ("plan", "dash"), seeds, 16, "arena")
    return {f: {str(s): group([r.metrics for r in sets[(f, s)]],
                              np.array([r.label == "covert" for r in sets[(f, s)]]))
                for s in seeds} for f in ("plan", "dash")}


def dirs(s: str) -> list[Path]:
    return [Path(p) for p in s.split(",")]


def report(cal: Calibration, fams: dict[str, dict[str, Group]]) -> None:
    c = cols(cal.features)
    for f, groups in fams.items():
        aucs = np.array([roc_auc(cal.logits(x[:, c]), y) for x, y in groups.values()])
        line = f"{f:<7} AUC {aucs.mean():.3f} ± {aucs.std():.3f} (min {aucs.min():.3f}, {len(aucs)} groups)"
        if f == "real":
            alarm = np.concatenate([cal.scores(x[:, c]) >= cal.threshold for x, _ in groups.values()])
            y = np.concatenate([y for _, y in groups.values()])
            line += (f"; false alarms on real walkers {alarm[~y].mean():.3f} "
                     f"({alarm[~y].sum()} of {(~y).sum()}), hiders caught {alarm[y].mean():.2f}")
        print(line, flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", required=True)
    ap.add_argument("--fit", default="0,1,2,3,4,10,11,12,13,14")
    ap.add_argument("--test", default="5,6,7,8,9,15,16,17,18,19")
    ap.add_argument("--fit-social", required=True)
    ap.add_argument("--test-social", required=True)
    ap.add_argument("--real", required=True)
    ap.add_argument("--out", type=Path, help="write the fitted prior's JSON here")
    a = ap.parse_args()
    train = plan_dash(a.runs, tuple(int(s) for s in a.fit.split(",")))
    train["social"] = scored_groups(dirs(a.fit_social))
    x = np.vstack([x for g in train.values() for x, _ in g.values()])
    y = np.concatenate([y for g in train.values() for _, y in g.values()])
    prior = calibrate(x[:, cols(DEFAULT_FEATURES)], y, DEFAULT_FEATURES, DEFAULT_L2)
    print("prior:", prior.to_json().replace("\n", " "))
    if a.out:
        prior.save(a.out)
    test = plan_dash(a.runs, tuple(int(s) for s in a.test.split(",")))
    test["social"] = scored_groups(dirs(a.test_social))
    test["real"] = scored_groups(dirs(a.real))
    print("fitted prior, on groups it was not fitted on:")
    report(prior, test)
    print("Calibration.default() as shipped, same groups:")
    report(Calibration.default(), test)


if __name__ == "__main__":
    main()
