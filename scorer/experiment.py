"""The paper's experiment over simulator run folders: per-run metrics, figures 4 and 5 (mean
sentry visibility and mean general visibility per run, covert blue, overt red), a table, the
accuracy and the ROC AUC. Threshold from a given calibration, else leave-one-out calibration
(each run scored by a calibration fitted on the other runs)."""

from __future__ import annotations

import csv
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from darkpath.scorer.classifier import DEFAULT_FEATURES, DEFAULT_L2, Calibration, CalibrationError, calibrate
from darkpath.scorer.dark_path import normalised_visibility
from darkpath.scorer.grid import OccupancyGrid, load_map
from darkpath.scorer.metrics import MetricParams
from darkpath.scorer.offline import RunResult, TracksError, score_run
from darkpath.scorer.visibility import load_or_build_general_visibility

__all__ = [
    "ExperimentResult",
    "calibrate_runs",
    "roc_auc",
    "run_dirs",
    "run_experiment",
    "score_runs",
]


def roc_auc(scores: np.ndarray, positive: np.ndarray) -> float:
    """Area under the ROC curve (Mann-Whitney, ties count half); NaN with one class only."""
    s = np.asarray(scores, dtype=float)
    y = np.asarray(positive, dtype=bool)
    pos, neg = s[y], s[~y]
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    diff = pos[:, None] - neg[None, :]
    return float(((diff > 0) + 0.5 * (diff == 0)).mean())


def run_dirs(runs_dir: str | Path) -> list[Path]:
    """Run folders (those holding a run.json) directly under runs_dir, by name."""
    runs_dir = Path(runs_dir)
    if not runs_dir.is_dir():
        raise TracksError(f"{runs_dir}: not a folder")
    dirs = sorted(p for p in runs_dir.iterdir() if (p / "run.json").is_file())
    if not dirs:
        raise TracksError(f"{runs_dir}: no run folders (sub-folders with run.json)")
    return dirs


def score_runs(
    runs_dir: str | Path,
    params: MetricParams | None = None,
    cache_dir: Path | None = None,
    log: Callable[[str], None] | None = None,
) -> list[RunResult]:
    """Metrics of every run's intruder; the generalized map is cached per map content."""
    runs_dir = Path(runs_dir)
    cache = cache_dir or runs_dir / ".darkpath-cache"
    vhats: dict[str, np.ndarray] = {}
    out = []
    dirs = run_dirs(runs_dir)
    for i, d in enumerate(dirs):
        grid: OccupancyGrid = load_map(d / "map.yaml")
        key = grid.digest()
        if key not in vhats:
            vhats[key] = normalised_visibility(load_or_build_general_visibility(grid, cache))
        out.append(score_run(d, grid, vhats[key], params))
        if log:
            log(f"scored {d.name} ({i + 1}/{len(dirs)})")
    return out


def _labels(results: list[RunResult]) -> np.ndarray:
    known = [r for r in results if r.label not in ("covert", "overt")]
    if known:
        raise CalibrationError(f"runs need label covert or overt; {known[0].name} has {known[0].label!r}")
    return np.array([r.label == "covert" for r in results])


def calibrate_runs(
    runs_dir: str | Path,
    features: tuple[str, ...] = DEFAULT_FEATURES,
    params: MetricParams | None = None,
    cue_weight: Mapping[str, float] | None = None,
) -> Calibration:
    """A calibration fitted on every labelled run under runs_dir (`darkpath scorer calibrate`);
    cue_weight as :func:`scorer.classifier.calibrate`'s."""
    from darkpath.scorer.classifier import feature_matrix, seen_features

    results = score_runs(runs_dir, params)
    x, names = seen_features(feature_matrix([r.metrics for r in results], features), features)
    if not names:
        raise CalibrationError(f"{runs_dir}: none of the features {list(features)} on any run")
    return calibrate(x, _labels(results), names, cue_weight=cue_weight)


def _margin(cal: Calibration, x: np.ndarray) -> np.ndarray:
    """Logit minus the threshold's logit: ranks like the score without saturated ties, and is
    comparable between the calibrations of a leave-one-out."""
    thr = min(max(cal.threshold, 1e-12), 1 - 1e-12)
    return cal.logits(x) - np.log(thr / (1 - thr))


@dataclass
class ExperimentResult:
    results: list[RunResult]
    scores: np.ndarray
    predicted_covert: np.ndarray
    accuracy: float
    auc: float
    feature_auc: dict[str, float]
    threshold_source: str
    files: list[Path] = field(default_factory=list)


def _figure(results: list[RunResult], key: str, title: str, ylabel: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vals = [r.metrics.get(key) for r in results]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.5 * len(results) + 2), 4.0))
    x = np.arange(len(results))
    heights = [v if v is not None else 0.0 for v in vals]
    colours = ["tab:blue" if r.label == "covert" else "tab:red" for r in results]
    ax.bar(x, heights, color=colours)
    for xi, v in zip(x, vals, strict=True):
        if v is None:
            ax.text(float(xi), 0, "n/a", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, [r.name for r in results], rotation=60, ha="right", fontsize=7)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(color="tab:blue", label="covert"), Patch(color="tab:red", label="overt")])
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def run_experiment(
    runs_dir: str | Path,
    out_dir: str | Path,
    calibration: Calibration | None = None,
    params: MetricParams | None = None,
    log: Callable[[str], None] | None = None,
) -> ExperimentResult:
    """Score every run, write fig4_sentry_visibility.png, fig5_general_visibility.png and
    runs.csv to out_dir; accuracy and ROC AUC of the covert score."""
    from darkpath.scorer.classifier import feature_matrix, seen_features

    log = log or (lambda s: print(s, file=sys.stderr))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    results = score_runs(runs_dir, params, log=log)
    y = _labels(results)
    feats = calibration.features if calibration else DEFAULT_FEATURES
    x = feature_matrix([r.metrics for r in results], feats)
    if calibration is not None:
        scores = calibration.scores(x)
        pred = scores >= calibration.threshold
        ranks = _margin(calibration, x)
        source = "given calibration"
    else:
        scores = np.full(len(results), np.nan)
        ranks = np.full(len(results), np.nan)
        pred = np.zeros(len(results), dtype=bool)
        for i in range(len(results)):
            rest = np.arange(len(results)) != i
            xr, names = seen_features(x[rest], feats)
            cal = calibrate(xr, y[rest], names)
            xi = feature_matrix([results[i].metrics], names)
            scores[i] = cal.scores(xi)[0]
            ranks[i] = _margin(cal, xi)[0]
            pred[i] = scores[i] >= cal.threshold
        source = "leave-one-out calibration"
    accuracy = float((pred == y).mean())
    auc = roc_auc(ranks, y)
    feature_auc = {}
    for j, f in enumerate(feats):
        ok = np.isfinite(x[:, j])
        feature_auc[f] = roc_auc(-x[ok, j], y[ok])  # lower visibility = covert
    files = [
        _figure(results, "mean_sentry_proximity", "Mean sentry visibility per run (cf. paper fig. 4)",
                "mean sentry-visibility proximity", out_dir / "fig4_sentry_visibility.png"),
        _figure(results, "mean_general_visibility", "Mean general visibility per run (cf. paper fig. 5)",
                "mean normalised general visibility", out_dir / "fig5_general_visibility.png"),
    ]  # fmt: skip
    table = out_dir / "runs.csv"
    cols = [
        "mean_sentry_proximity",
        "time_in_view_fraction",
        "mean_general_visibility",
        "dark_path_conformity",
        "mean_speed",
        "slow_fraction",
    ]
    with table.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["run", "label", "source", *cols, "covert_score", "predicted", "correct"])
        for r, s, p, yi in zip(results, scores, pred, y, strict=True):
            vals = ["" if r.metrics.get(c) is None else f"{r.metrics[c]:.4f}" for c in cols]
            verdict = "covert" if p else "overt"
            w.writerow([r.name, r.label, r.source, *vals, f"{s:.4f}", verdict, int(p == yi)])
    files.append(table)
    return ExperimentResult(results, scores, pred, accuracy, auc, feature_auc, source, files)


# ---- the cross-family protocol ------------------------------------------------------------


@dataclass
class CrossFamilyResult:
    """ROC AUC of a calibration fitted on one behaviour family and scored on another, per
    direction ("plan->dash") and seed; summary per direction: mean, std, min."""

    features: tuple[str, ...]
    auc: dict[str, list[float]]
    seeds: list[int]

    def summary(self) -> dict[str, dict[str, float]]:
        return {d: {"mean": float(np.mean(v)), "std": float(np.std(v)), "min": float(np.min(v))}
                for d, v in self.auc.items()}

    @property
    def worst_mean(self) -> float:
        """The protocol's figure of merit: the lower of the directions' mean AUC."""
        return min(s["mean"] for s in self.summary().values())


def cross_family(
    sets: dict[tuple[str, int], list[RunResult]],
    features: tuple[str, ...] = DEFAULT_FEATURES,
    l2: float = DEFAULT_L2,
) -> CrossFamilyResult:
    """For every seed and ordered pair of families (train, test): calibrate on the train
    family's runs of that seed, ROC AUC of the covert score on the test family's runs of the
    same seed (no run is ever both). A feature the train runs never show is left out of that
    calibration (as `darkpath scorer calibrate` does)."""
    from darkpath.scorer.classifier import feature_matrix, seen_features

    families = sorted({f for f, _ in sets})
    seeds = sorted({s for _, s in sets})
    auc: dict[str, list[float]] = {}
    for a in families:
        for b in families:
            if a == b:
                continue
            key = f"{a}->{b}"
            for s in seeds:
                if (a, s) not in sets or (b, s) not in sets:
                    continue
                tr, te = sets[(a, s)], sets[(b, s)]
                x, names = seen_features(feature_matrix([r.metrics for r in tr], features),
                                         features)
                cal = calibrate(x, _labels(tr), names, l2)
                sc = cal.logits(feature_matrix([r.metrics for r in te], cal.features))
                auc.setdefault(key, []).append(roc_auc(sc, _labels(te)))
    if not auc:
        raise CalibrationError("the cross-family protocol needs two families with a common seed")
    return CrossFamilyResult(tuple(features), auc, seeds)


def select_features(
    sets: dict[tuple[str, int], list[RunResult]],
    candidates: tuple[str, ...],
    start: tuple[str, ...] = (),
    max_features: int = 5,
    l2: float = DEFAULT_L2,
) -> list[CrossFamilyResult]:
    """Greedy forward selection by the cross-family protocol only: from ``start`` add the
    candidate that most raises the worse direction's mean cross-family AUC, while it rises.
    Returns the result of every accepted step (the last is the choice)."""
    chosen = tuple(start)
    steps: list[CrossFamilyResult] = []
    best = cross_family(sets, chosen, l2).worst_mean if chosen else 0.0
    if chosen:
        steps.append(cross_family(sets, chosen, l2))
    while len(chosen) < max_features:
        trials = [cross_family(sets, (*chosen, f), l2) for f in candidates if f not in chosen]
        if not trials:
            break
        top = max(trials, key=lambda r: r.worst_mean)
        if top.worst_mean <= best + 1e-3:
            break
        chosen, best = top.features, top.worst_mean
        steps.append(top)
    return steps
