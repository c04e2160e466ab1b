"""`darkpath scorer --site S` (the service), `darkpath scorer calibrate --runs DIR` (labelled
runs) and `darkpath scorer calibrate --simulate N --site S` (no labelled runs: N simulated
runs on the site's own map, the guards' beat from ``scorer.guard_beat`` or generated; the
calibration is stored next to the site file, named by the map's digest, reused while the map
is unchanged, and set as ``scorer.calibration`` in the site file)."""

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
    c = sp.add_parser("calibrate", help="fit the covert score on labelled or simulated runs")
    src = c.add_mutually_exclusive_group(required=True)
    src.add_argument("--runs", type=Path, help="folder of run folders (run.json labels)")
    src.add_argument("--simulate", type=int, metavar="N",
                     help="simulate N runs on the --site's map instead (no labelled runs)")
    c.add_argument("--seed", type=int, default=0, help="--simulate: seed of the runs")
    c.add_argument("--workers", type=int, default=None, help="--simulate: processes (default 2)")
    c.add_argument("--force", action="store_true", help="--simulate: ignore a cached calibration")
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
    if args.simulate is not None:
        return run_calibrate_simulated(args)
    import yaml

    from darkpath.scorer.classifier import DEFAULT_FEATURES, PAPER_FEATURES
    from darkpath.scorer.experiment import calibrate_runs

    features: tuple[str, ...]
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


def run_calibrate_simulated(args: argparse.Namespace) -> int:
    import sys
    import time

    import numpy as np
    import yaml

    from darkpath.scorer.classifier import Calibration, CalibrationError
    from darkpath.scorer.configure import metric_params, site_grid_and_visibility
    from darkpath.scorer.dark_path import normalised_visibility
    from darkpath.scorer.grid import MapError
    from darkpath.sim.site_calibration import calibration_path, simulate_calibration

    if args.calib_site is None:
        raise CommandError("--simulate needs --site S (the site whose map to simulate on)")
    site = site_or_exit(args.calib_site)
    t0 = time.perf_counter()

    def vis_progress(f: float) -> None:
        print(f"\rgeneralized visibility {100 * f:5.1f}%", end="", file=sys.stderr, flush=True)

    def run_progress(done: int, total: int) -> None:
        print(f"\r[{100 * done // total:3d}%] simulated {done}/{total} runs", end="",
              file=sys.stderr, flush=True)

    try:
        grid, vis = site_grid_and_visibility(site, vis_progress)
        print(file=sys.stderr)
        out = args.out or calibration_path(args.calib_site.resolve().parent, grid)
        cal = None
        if out.is_file() and not args.force:
            cached = Calibration.load(out)
            if cached.n_runs == args.simulate:
                cal = cached
                print(f"map unchanged: using {out} (--force to simulate again)", file=sys.stderr)
        if cal is None:
            beat = None if site.scorer.guard_beat is None else np.asarray(site.scorer.guard_beat)
            cal = simulate_calibration(grid, normalised_visibility(vis), args.simulate,
                                       metric_params(site.scorer), beat=beat, seed=args.seed,
                                       workers=args.workers, progress=run_progress)
            print(file=sys.stderr)
            cal.save(out)
    except (MapError, CalibrationError, ValueError) as exc:
        raise CommandError(f"{args.calib_site}: {exc}") from None
    print(cal.to_json())
    print(f"wrote {out} in {time.perf_counter() - t0:.1f} s")
    data = yaml.safe_load(args.calib_site.read_text())
    data.setdefault("scorer", {})["calibration"] = str(out.resolve())
    args.calib_site.write_text(yaml.safe_dump(data, sort_keys=False))
    print(f"set scorer.calibration in {args.calib_site}")
    return 0
