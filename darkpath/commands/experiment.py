"""`darkpath experiment --runs DIR [--out DIR] [--calibration F.json]`: the paper's experiment
on simulator runs: figures 4 and 5 as PNG, a table (CSV, also printed), accuracy, ROC AUC."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from darkpath.common import CommandError, print_json


def add_parser(sub) -> None:
    p = sub.add_parser("experiment", help="score simulator runs; write the paper's figures 4, 5")
    p.add_argument("--runs", type=Path, required=True, help="folder of run folders")
    p.add_argument("--out", type=Path, help="output folder (default: RUNS/experiment)")
    p.add_argument("--calibration", type=Path, help="calibration JSON; default leave-one-out")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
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
    rows = []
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
