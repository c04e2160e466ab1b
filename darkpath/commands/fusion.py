"""`darkpath fusion --site S`: the site's multi-camera particle-filter tracker."""

from __future__ import annotations

import argparse

from darkpath.common import add_site_argument, site_or_exit


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fusion", help="track every person from all cameras' blobs")
    add_site_argument(p)
    p.add_argument("--id", default="main", help="instance id")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from darkpath.fusion.service import FusionService

    return FusionService(site_or_exit(args.site, cameras=()), args.id).run()
