"""`darkpath sim experiment|run`: synthetic runs of the paper's protocol (sim/README.md)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("sim", help="generate synthetic sites, videos and ground truth")
    ssub = p.add_subparsers(dest="sim_command", required=True)
    e = ssub.add_parser("experiment", help="write N runs (alternating covert/overt) to a folder")
    e.add_argument("--runs", type=int, default=16, help="number of runs (default 16)")
    e.add_argument("--out", type=Path, required=True, help="output folder (run01, run02, ...)")
    e.add_argument("--site", choices=["arena", "office"], default="arena")
    e.add_argument("--seed", type=int, default=0,
                   help="experiment seed; another seed is a held-out set (default 0)")
    e.add_argument("--duration", type=float, default=None,
                   help="seconds per run (default: until the intruder reaches the goal)")
    e.add_argument("--workers", type=int, default=None, help="parallel processes (default 2)")
    e.add_argument("--family", choices=["plan", "dash"], default="plan",
                   help="behaviour family: plan (planned hiding, steady walkers) or dash "
                        "(wait behind cover then dash, strollers)")
    r = ssub.add_parser("run", help="write one run folder")
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--label", choices=["covert", "overt"], required=True)
    r.add_argument("--seed", type=int, default=1)
    r.add_argument("--site", choices=["arena", "office"], default="arena")
    r.add_argument("--site-seed", type=int, default=0)
    r.add_argument("--duration", type=float, default=None)
    r.add_argument("--fps", type=float, default=15.0)
    r.add_argument("--walkers", type=int, default=0, help="ordinary walkers to add")
    r.add_argument("--standing-guards", type=int, default=0)
    r.add_argument("--robots", type=int, default=0, help="friendly robots to add")
    r.add_argument("--family", choices=["plan", "dash"], default="plan", help="behaviour family")
    r.add_argument("--tape", default=None, metavar="X0,Y0,X1,Y1",
                   help="a fluttering distractor: barrier tape 1.2 m high between two points")
    r.add_argument("--floor-trousers", action="store_true",
                   help="walkers wear trousers of the floor's grey (split by the background)")
    r.add_argument("--pairs", type=int, default=0,
                   help="walkers who each walk with a companion side by side")
    r.add_argument("--standers", type=int, default=0,
                   help="people in view from the first frame who stand 4-14 s, then leave "
                        "(a background trained on a busy scene)")
    r.add_argument("--lingerers", type=int, default=0,
                   help="walkers who come in, stand at one spot for 40-70 s (longer than the "
                        "background's absorb_after_s), then leave")
    r.add_argument("--image-size", default=None, metavar="W,H",
                   help="every camera's frames at W x H pixels, same view (default: the "
                        "site's, 640,480)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from darkpath.sim.experiment import ExperimentError, make_experiment, make_run, print_progress

    t0 = time.perf_counter()
    try:
        if args.sim_command == "experiment":
            paths = make_experiment(args.out, runs=args.runs, site=args.site, seed=args.seed,
                                    duration_s=args.duration, progress=print_progress,
                                    workers=args.workers, family=args.family)
        else:
            def show(f: float) -> None:
                sys.stderr.write(f"\r[{100 * f:5.1f}%] {args.out}")
                sys.stderr.flush()

            tape = None
            if args.tape:
                from darkpath.sim.render import Tape

                try:
                    x0, y0, x1, y1 = (float(v) for v in args.tape.split(","))
                except ValueError:
                    raise ExperimentError(f"--tape {args.tape!r}: expected X0,Y0,X1,Y1 metres") from None
                tape = Tape((x0, y0, 1.2), (x1, y1, 1.2), seed=args.seed)
            size = None
            if args.image_size:
                try:
                    w, h = (int(v) for v in args.image_size.split(","))
                except ValueError:
                    raise ExperimentError(f"--image-size {args.image_size!r}: expected W,H "
                                          "pixels") from None
                size = (w, h)
            paths = [make_run(args.out, site=args.site, label=args.label, seed=args.seed,
                              duration_s=args.duration, fps=args.fps, site_seed=args.site_seed,
                              walkers=args.walkers, standing_guards=args.standing_guards,
                              robots=args.robots, progress=show, family=args.family, tape=tape,
                              floor_trousers=args.floor_trousers, pairs=args.pairs,
                              standers=args.standers, lingerers=args.lingerers,
                              image_size=size)]
            sys.stderr.write("\n")
    except (ExperimentError, ValueError) as exc:
        print(f"darkpath sim: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {len(paths)} run(s) to {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0
