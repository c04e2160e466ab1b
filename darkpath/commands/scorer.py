"""`darkpath scorer --site S` (the service) and `darkpath scorer calibrate --runs DIR`."""

from __future__ import annotations

import argparse
from pathlib import Path

from darkpath.common import CommandError, site_or_exit


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("scorer", help="score tracks for covert behaviour (service), or calibrate")
    p.add_argument("--site", type=Path, help="site YAML file")
    p.add_argument("--id", default="main", help="instance id")
    p.set_defaults(func=run)
    sp = p.add_subparsers(dest="scorer_command", metavar="SUBCOMMAND")
    c = sp.add_parser("calibrate", help="fit the covert-score threshold on labelled runs")
    c.add_argument("--runs", type=Path, required=True, help="folder of run folders (run.json labels)")
    c.add_argument("--out", type=Path, default=None,
                   help="calibration JSON (default: <runs>/scorer_calibration.json)")
    c.add_argument("--site", dest="calib_site", type=Path, default=None,
                   help="also set scorer.calibration in this site file")
    c.add_argument("--features", default=None,
                   help="comma-separated metrics (default: sentry proximity, general visibility, "
                        "median speed; 'paper' for the paper's two)")
    c.set_defaults(func=run_calibrate)


def run(args: argparse.Namespace) -> int:
    if args.site is None:
        raise CommandError("--site is required (or use `darkpath scorer calibrate --runs DIR`)")
    from darkpath.scorer.service import ScorerService

    return ScorerService(site_or_exit(args.site, cameras=()), args.id).run()


def run_calibrate(args: argparse.Namespace) -> int:
    import yaml

    from darkpath.scorer.classifier import DEFAULT_FEATURES, PAPER_FEATURES
    from darkpath.scorer.experiment import calibrate_runs

    if args.features is None:
        features = DEFAULT_FEATURES
    elif args.features == "paper":
        features = PAPER_FEATURES
    else:
        features = tuple(f.strip() for f in args.features.split(",") if f.strip())
    cal = calibrate_runs(args.runs, features)
    out = args.out or args.runs / "scorer_calibration.json"
    cal.save(out)
    print(cal.to_json())
    print(f"wrote {out}")
    if args.calib_site is not None:
        data = yaml.safe_load(args.calib_site.read_text())
        data.setdefault("scorer", {})["calibration"] = str(out.resolve())
        args.calib_site.write_text(yaml.safe_dump(data, sort_keys=False))
        print(f"set scorer.calibration in {args.calib_site}")
    return 0
