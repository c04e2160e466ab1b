"""`darkpath demo`: the paper's arena experiment end to end (see darkpath/demo.py)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the arena experiment end to end on the built-in site")
    p.add_argument("--out", type=Path, default=Path("demo-out"), help="output folder")
    p.add_argument("--runs", type=int, default=8, help="simulated runs (half covert, half overt)")
    p.add_argument("--live", type=int, default=2, help="runs to play through the live services")
    p.add_argument("--speed", type=float, default=2.0, help="playback speed of the live runs")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=None, help="cap each run's length, seconds")
    p.add_argument("--console", action="store_true",
                   help="serve the web console during the live runs, then on one run looping until Ctrl-C")
    p.add_argument("--console-port", type=int, default=None, help="the console's port (default: a free one)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from darkpath.demo import run_demo

    return run_demo(args.out, runs=args.runs, live=args.live, speed=args.speed, seed=args.seed,
                    duration_s=args.duration, console=args.console, console_port=args.console_port)
