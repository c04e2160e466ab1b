"""`darkpath check-config SITE`: validate a site file and summarise it.

On one host of several, ``--camera NAME`` checks only the sources of the cameras that host runs
and ``--core`` checks a core host (the map, no camera source)."""

from __future__ import annotations

import argparse
from pathlib import Path

from darkpath.schemas.config import ConfigError, SiteConfig, load_site, summary


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check-config", help="validate a site YAML and print a summary")
    p.add_argument("site", type=Path)
    host = p.add_mutually_exclusive_group()
    host.add_argument("--camera", action="append", metavar="NAME",
                      help="this host runs the edge of NAME (repeatable): only these cameras' "
                      "sources must exist here (default: every camera of the file)")
    host.add_argument("--core", action="store_true",
                      help="this host runs the router, fusion, scorer and bridge: the map must "
                      "be there, no camera source is checked")
    p.set_defaults(func=run)


def host_cameras(args: argparse.Namespace) -> list[str] | None:
    """The cameras whose sources this host must hold (None: all)."""
    if args.core:
        return []
    return list(args.camera) if args.camera else None


def check_host(cfg: SiteConfig, core: bool) -> None:
    """What the host's role needs beyond the schema: the core needs the map."""
    if core:
        cfg.require_map("the core (scorer)")


def run(args: argparse.Namespace) -> int:
    try:
        cfg = load_site(args.site, cameras=host_cameras(args))
        check_host(cfg, args.core)
    except ConfigError as exc:
        print(f"{args.site}: invalid ({len(exc.problems)} problem(s))")
        print(str(exc))
        return 2
    print(summary(cfg))
    print("ok")
    return 0
