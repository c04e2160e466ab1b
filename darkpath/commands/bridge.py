"""`darkpath bridge --site S`: intercept targets -> ROS 2 /goal_pose over Zenoh."""

from __future__ import annotations

import argparse

from darkpath.common import add_site_argument, site_or_exit


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bridge", help="forward intercept targets to a ROS 2 robot (PoseStamped CDR)")
    add_site_argument(p)
    p.add_argument("--id", default="main", help="instance id")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from darkpath.bridge.service import BridgeService

    return BridgeService(site_or_exit(args.site, cameras=()), args.id).run()
