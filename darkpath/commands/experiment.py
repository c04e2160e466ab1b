"""`darkpath experiment --runs DIR [--out DIR] [--calibration F.json]`: the paper's experiment
on simulator runs: figures 4 and 5 as PNG, a table (CSV, also printed), accuracy, ROC AUC.

`darkpath experiment --cross-family --out DIR [--site arena] [--seeds 0,1,2] [--n 16]
[--features a,b | --select]`: the cross-family protocol: simulated runs of each behaviour
family (sim.experiment.FAMILIES) per seed, a calibration fitted on one family and scored on the
other, both ways, per seed; ROC AUC per direction with its mean, spread and minimum.
``--select`` chooses the features by that protocol (greedy forward selection)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypedDict

from darkpath.common import CommandError, print_json

CANDIDATES = (
    "mean_sentry_proximity", "time_in_view_fraction", "mean_general_visibility",
    "mean_visibility_quantile", "gaze_contingency", "watched_fraction", "hidden_stop_fraction",
    "cover_stop_fraction", "open_stop_fraction", "cover_fraction", "watched_stop_contrast",
    "sight_contingency", "cover_stop_share", "relative_exposure", "dark_path_conformity",
    "mean_speed", "moving_speed", "slow_fraction",
    "stopped_fraction", "stops_per_min", "mean_stop_s", "duration_s",
)


def add_parser(sub) -> None:
    p = sub.add_parser("experiment", help="score simulator runs; write the paper's figures 4, 5")
    p.add_argument("--runs", type=Path, help="folder of run folders")
    p.add_argument("--out", type=Path, help="output folder (default: RUNS/experiment)")
    p.add_argument("--calibration", type=Path, help="calibration JSON; default leave-one-out")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--cross-family", action="store_true",
                   help="calibrate on one behaviour family, test on the other, both ways")
    p.add_argument("--site", default="arena", choices=["arena", "office"],
                   help="cross-family: the simulated site")
    p.add_argument("--seeds", default="0,1,2", help="cross-family: comma-separated seeds")
    p.add_argument("--n", type=int, default=16, help="cross-family: runs per family and seed")
    p.add_argument("--features", default=None, help="cross-family: comma-separated metrics "
                   "(default: the scorer's default features)")
    p.add_argument("--l2", type=float, default=None,
                   help="cross-family: L2 penalty of the fit (default: the scorer's)")
    p.add_argument("--select", action="store_true",
                   help="cross-family: choose the features by the protocol")
    p.set_defaults(func=run)


class _Row(TypedDict):
    run: str
    label: str
    mean_sentry_proximity: float | None
    mean_general_visibility: float | None
    dark_path_conformity: float | None
    covert_score: float
    predicted: str


def run(args: argparse.Namespace) -> int:
    if args.cross_family:
        return run_cross_family(args)
    if args.runs is None:
        raise CommandError("--runs is required (or --cross-family --out DIR)")
    from darkpath.scorer.classifier import Calibration, CalibrationError
    from darkpath.scorer.experiment import run_experiment
    from darkpath.scorer.grid import MapError
    from darkpath.scorer.offline import TracksError

    out = args.out or args.runs / "experiment"
    try:
        cal = Calibration.load(args.calibration) if args.calibration else None
        res = run_experiment(args.runs, out, cal)
    except (MapError, TracksError, CalibrationError) as exc:
        raise CommandError(str(exc)) from None
    rows: list[_Row] = []
    for r, s, p in zip(res.results, res.scores, res.predicted_covert, strict=True):
        m = r.metrics
        rows.append(
            {
                "run": r.name,
                "label": r.label,
                "mean_sentry_proximity": m.get("mean_sentry_proximity"),
                "mean_general_visibility": m.get("mean_general_visibility"),
                "dark_path_conformity": m.get("dark_path_conformity"),
                "covert_score": float(s),
                "predicted": "covert" if p else "overt",
            }
        )
    summary = {
        "runs": len(rows),
        "accuracy": res.accuracy,
        "roc_auc": res.auc,
        "feature_auc": res.feature_auc,
        "threshold": res.threshold_source,
        "files": [str(f) for f in res.files],
    }
    if args.json:
        print_json({**summary, "table": rows})
        return 0
    fmt = "{:<24} {:<7} {:>9} {:>9} {:>9} {:>7} {:<7}"
    print(fmt.format("run", "label", "sentry", "genvis", "conform", "score", "pred"))

    def f(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.4f}"

    for row in rows:
        print(fmt.format(row["run"][:24], row["label"], f(row["mean_sentry_proximity"]),
                         f(row["mean_general_visibility"]), f(row["dark_path_conformity"]),
                         f"{row['covert_score']:.3f}", row["predicted"]))  # fmt: skip
    print(f"accuracy {res.accuracy:.3f} ({res.threshold_source}), ROC AUC {res.auc:.3f}")
    for k, v in res.feature_auc.items():
        print(f"  AUC of {k} alone (lower = covert): {v:.3f}")
    for p in res.files:
        print(f"wrote {p}", file=sys.stderr)
    return 0


def run_cross_family(args: argparse.Namespace) -> int:
    from darkpath.scorer.classifier import DEFAULT_FEATURES, DEFAULT_L2, CalibrationError
    from darkpath.scorer.experiment import cross_family, select_features
    from darkpath.scorer.grid import MapError
    from darkpath.scorer.offline import TracksError
    from darkpath.sim.experiment import FAMILIES, ExperimentError

    if args.out is None:
        raise CommandError("--cross-family needs --out DIR (simulated runs are kept there)")
    try:
        seeds = tuple(int(s) for s in args.seeds.split(",") if s.strip())
    except ValueError:
        raise CommandError(f"--seeds: comma-separated integers, got {args.seeds!r}") from None
    if not seeds or args.n < 4:
        raise CommandError("--cross-family needs at least one seed and --n >= 4")
    features = DEFAULT_FEATURES
    l2 = DEFAULT_L2 if args.l2 is None else args.l2
    if args.features:
        features = tuple(f.strip() for f in args.features.split(",") if f.strip())
    try:
        sets = family_sets(args.out, FAMILIES, seeds, args.n, args.site,
                           lambda s: print(s, file=sys.stderr))
        if args.select:
            steps = select_features(sets, CANDIDATES, l2=l2)
            for st in steps:
                print(f"  + {st.features[-1]:<26} worst-direction mean AUC {st.worst_mean:.3f}",
                      file=sys.stderr)
            res = steps[-1]
        else:
            res = cross_family(sets, features, l2)
    except (MapError, TracksError, CalibrationError, ExperimentError) as exc:
        raise CommandError(str(exc)) from None
    out = {"site": args.site, "seeds": list(seeds), "runs_per_set": args.n, "l2": l2,
           "features": list(res.features), "auc": res.auc, "summary": res.summary()}
    if args.json:
        print_json(out)
        return 0
    print(f"features: {', '.join(res.features)} (L2 {l2})")
    for d, s in res.summary().items():
        per = " ".join(f"{v:.3f}" for v in res.auc[d])
        print(f"{d:<12} AUC {s['mean']:.3f} ± {s['std']:.3f} (min {s['min']:.3f}; per seed {per})")
    return 0


def family_sets(
    root: str | Path,
    families: tuple[str, ...],
    seeds: tuple[int, ...],
    runs: int = 16,
    site: str = "arena",
    log: Callable[[str], None] | None = None,
) -> dict:
    """Simulated run folders root/<site>-<family>-seed<seed> (made without rendering when
    absent: ground-truth trajectories) scored, by (family, seed)."""
    from darkpath.scorer.experiment import run_dirs, score_runs
    from darkpath.sim.experiment import make_experiment

    root = Path(root)
    out = {}
    for fam in families:
        for s in seeds:
            d = root / f"{site}-{fam}-seed{s}"
            if not (d / "run01" / "run.json").is_file() or len(run_dirs(d)) < runs:
                make_experiment(d, runs=runs, site=site, seed=s, render=False, family=fam)
            out[(fam, s)] = score_runs(d, cache_dir=root / ".darkpath-cache")
            if log:
                log(f"scored {d.name}")
    return out
