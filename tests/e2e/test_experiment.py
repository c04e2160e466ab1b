"""The paper's experiment (section 6) on the simulated arena, scored on the true trajectories:
16 runs (8 covert, 8 overt, patrolling guard), classified with a calibration fitted on 16
other runs (another seed: other start/goal pairs, guard beats and appearances)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from darkpath.scorer.classifier import PAPER_FEATURES, feature_matrix
from darkpath.scorer.experiment import calibrate_runs, run_experiment, score_runs

# the paper's two metrics and the speed while moving: on this simulator's family speed
# separates by construction, so this is the within-family (paper's protocol) feature set; the
# default features are chosen across families and checked below too; weighted equally (the
# default cue set's CUE_WEIGHT belongs to that set)
PROTOCOL_FEATURES = (*PAPER_FEATURES, "moving_speed")


@pytest.fixture(scope="module")
def experiment(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    from darkpath.sim.experiment import make_experiment

    root = tmp_path_factory.mktemp("experiment")
    test = root / "seed0"
    held = root / "seed7"
    make_experiment(test, runs=16, seed=0, render=False)
    make_experiment(held, runs=16, seed=7, render=False)
    return test, held


def test_classified_with_a_threshold_from_other_runs(experiment: tuple[Path, Path], tmp_path: Path) -> None:
    test, held = experiment
    cal = calibrate_runs(held, PROTOCOL_FEATURES, cue_weight={})
    res = run_experiment(test, tmp_path / "figures", cal, log=lambda s: None)
    right = int(((np.array([r.label == "covert" for r in res.results])) == res.predicted_covert).sum())
    print(f"{right}/16 right, AUC {res.auc:.3f}")
    assert len(res.results) == 16
    assert right >= 15
    assert res.auc >= 0.9
    names = {p.name for p in res.files}
    assert {"fig4_sentry_visibility.png", "fig5_general_visibility.png", "runs.csv"} <= names
    assert all(p.stat().st_size > 10_000 for p in res.files if p.suffix == ".png")
    # the default (cross-family) features on the same protocol: ranked nearly as well
    res_default = run_experiment(test, tmp_path / "default", calibrate_runs(held), log=lambda s: None)
    print(f"default features: AUC {res_default.auc:.3f}, accuracy {res_default.accuracy:.3f}")
    assert res_default.auc >= 0.9


def test_covert_runs_stay_out_of_the_guards_view(experiment: tuple[Path, Path]) -> None:
    """Every covert run has lower mean sentry visibility than every overt run the guard saw.
    An overt walker the guard never happened to face scores 0 like a hider (5-8 % of simulated
    crossings): those are counted and must stay a minority."""
    test, _ = experiment
    results = score_runs(test)
    sentry = {r.name: r.metrics["mean_sentry_proximity"] for r in results}
    seen = {r.name: r.metrics["time_in_view_fraction"] for r in results}
    covert = [sentry[r.name] for r in results if r.label == "covert"]
    overt_seen = [sentry[r.name] for r in results if r.label == "overt" and seen[r.name] > 0]
    unseen_overt = sum(1 for r in results if r.label == "overt" and not seen[r.name] > 0)
    print(f"covert max {max(covert):.3f}, overt (seen) min {min(overt_seen):.3f}, "
          f"unseen overt {unseen_overt}")
    assert max(covert) < min(overt_seen)
    assert unseen_overt <= 2
    assert np.median(covert) < np.median([sentry[r.name] for r in results if r.label == "overt"])


def test_paper_metrics_alone_separate_most_runs(experiment: tuple[Path, Path]) -> None:
    test, held = experiment
    cal = calibrate_runs(held, PAPER_FEATURES)
    results = score_runs(test)
    pred = cal.scores(feature_matrix([r.metrics for r in results], PAPER_FEATURES)) >= cal.threshold
    right = int((np.array([r.label == "covert" for r in results]) == pred).sum())
    print(f"paper's two metrics: {right}/16")
    assert right >= 13


def test_cross_family_protocol_and_the_default_prior(tmp_path: Path) -> None:
    """Calibrated on one behaviour family and scored on the other, both ways; and the
    default prior (no labelled runs) on seeds and families it was not fitted on."""
    from darkpath.commands.experiment import family_sets
    from darkpath.scorer.classifier import DEFAULT_FEATURES, Calibration
    from darkpath.scorer.experiment import _labels, cross_family, roc_auc

    # the protocol's 16 runs per family and seed (with 12, 6 against 6 per seed, one pair
    # moves the AUC by 0.03)
    sets = family_sets(tmp_path, ("plan", "dash"), (21, 22), runs=16)
    res = cross_family(sets)
    print({d: round(s["mean"], 3) for d, s in res.summary().items()})
    assert set(res.auc) == {"plan->dash", "dash->plan"} and all(len(v) == 2 for v in res.auc.values())
    assert all(s["mean"] >= 0.75 for s in res.summary().values())
    prior = Calibration.default()
    for fam in ("plan", "dash"):
        runs = sets[(fam, 21)] + sets[(fam, 22)]
        auc = roc_auc(prior.logits(feature_matrix([r.metrics for r in runs], DEFAULT_FEATURES)),
                      _labels(runs))
        print(f"default prior on {fam}: AUC {auc:.3f}")
        assert auc >= 0.8
