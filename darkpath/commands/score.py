"""`darkpath score (--site S | --map M.yaml) --tracks FILE.csv [--calibration F.json]`.

Scores every track of a tracks CSV (columns ``t,track_id,x,y`` and optionally ``role``; t in
seconds, x, y in metres in the site frame; role ``guard`` marks a guard, ``robot`` the robot,
neither is scored) and prints per-track metrics (scorer.metrics: every cue, with its rule),
covert score, verdict and each feature's contribution to the score as JSON. Missing metrics
(e.g. sentry visibility with no guard) are null and listed under ``missing``; a track too
short to score has verdict ``insufficient``. Without a site or --calibration the default
prior scores (scorer.classifier.Calibration.default); with --site, the site's calibration
and ``scorer.threshold`` as the scorer service uses them. Bad input (a file of one row per
track, guards only, times going backwards within a track, a map not containing the tracks)
is a one-line error naming the file and the track.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from darkpath.common import CommandError, print_json


def add_parser(sub) -> None:
    p = sub.add_parser("score", help="score a tracks CSV offline (metrics, covert score, verdict)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--site", type=Path, help="site YAML (its map, scorer settings, calibration)")
    src.add_argument("--map", type=Path, help="ROS map_server YAML")
    p.add_argument("--tracks", type=Path, required=True, help="CSV t,track_id,x,y[,role]")
    p.add_argument("--calibration", type=Path, help="calibration JSON (darkpath scorer calibrate)")
    p.add_argument("--cache", type=Path, help="visibility cache folder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from darkpath.scorer.classifier import Calibration, CalibrationError
    from darkpath.scorer.dark_path import normalised_visibility
    from darkpath.scorer.grid import MapError, load_map
    from darkpath.scorer.metrics import MetricParams
    from darkpath.scorer.offline import TracksError, read_tracks_csv, score_tracks
    from darkpath.scorer.visibility import load_or_build_general_visibility

    params = MetricParams()
    cal_path = args.calibration
    cache = args.cache
    scorer_cfg = None
    if args.site is not None:
        from darkpath.common import site_or_exit
        from darkpath.scorer.configure import metric_params

        site = site_or_exit(args.site, cameras=())
        map_path = Path(site.require_map("score").path)
        scorer_cfg = site.scorer
        params = metric_params(scorer_cfg)
        cal_path = cal_path or scorer_cfg.calibration
        cache = cache or scorer_cfg.visibility_cache
    else:
        map_path = args.map
    cache = cache or map_path.parent / ".darkpath-cache"
    try:
        grid = load_map(map_path)
        if not grid.free.any():
            raise MapError(f"{map_path}: the map has no free cells")
        tracks = read_tracks_csv(args.tracks)
        if args.calibration is None and scorer_cfg is not None:
            from darkpath.scorer.configure import calibration

            cal = calibration(scorer_cfg)  # as the scorer service: the site's threshold too
        else:
            cal = Calibration.load(cal_path) if cal_path else Calibration.default()
        vis = load_or_build_general_visibility(grid, cache, _progress)
        results = score_tracks(grid, tracks, normalised_visibility(vis), cal, params,
                               where=str(args.tracks))
    except (MapError, TracksError, CalibrationError) as exc:
        raise CommandError(str(exc)) from None
    print_json(
        {
            "map": str(map_path),
            "tracks_file": str(args.tracks),
            "calibrated": cal_path is not None,
            "calibration": str(cal_path) if cal_path else "default prior",
            "threshold": cal.threshold,
            "features": list(cal.features),
            "tracks": results,
        }
    )
    return 0


def _progress(frac: float) -> None:
    print(f"\rgeneralized visibility {100 * frac:5.1f}%", end="", file=sys.stderr, flush=True)
    if frac >= 1.0:
        print(file=sys.stderr)
