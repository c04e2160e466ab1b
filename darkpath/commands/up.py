"""`darkpath up --site S`: start the router and every built service of a site."""

from __future__ import annotations

import argparse

from darkpath.common import add_site_argument, site_or_exit
from darkpath.launcher import Launcher, site_children


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("up", help="start the site's router and services as child processes")
    add_site_argument(p)
    p.add_argument("--no-router", action="store_true", help="use an external router (zenohd)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    site = site_or_exit(args.site)
    specs, missing = site_children(site, args.site.resolve(), router=not args.no_router)
    if missing:
        print(f"[up] not built yet, not started: {', '.join(missing)}", flush=True)
    print(f"[up] site {site.site}: starting {', '.join(s.name for s in specs)}", flush=True)
    return Launcher(specs).run(args.duration)
