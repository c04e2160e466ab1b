"""`darkpath check-config SITE`: validate a site file and summarise it."""

from __future__ import annotations

import argparse
from pathlib import Path

from darkpath.checks import site_problems
from darkpath.schemas.config import ConfigError, load_site, summary


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check-config", help="validate a site YAML and print a summary")
    p.add_argument("site", type=Path)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        cfg = load_site(args.site)
    except ConfigError as exc:
        print(f"{args.site}: invalid ({len(exc.problems)} problem(s))")
        print(str(exc))
        return 2
    print(summary(cfg))
    problems, notes = site_problems(cfg)
    for n in notes:
        print(f"  {n}")
    if problems:
        print(f"{args.site}: invalid ({len(problems)} problem(s))")
        for p in problems:
            print(f"{args.site}: {p}")
        return 2
    print("ok")
    return 0
