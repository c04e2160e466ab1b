"""`darkpath edge --site S --camera C`: one camera's agent (run one per camera host)."""

from __future__ import annotations

import argparse

from darkpath.common import CommandError, add_site_argument, site_or_exit


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("edge", help="run the edge agent of one camera")
    add_site_argument(p)
    p.add_argument("--camera", required=True, help="camera name in the site file")
    p.add_argument("--id", default=None, help="instance id (default: the camera name)")
    p.add_argument("--exit-at-end", action="store_true", help="stop when a video file ends")
    p.add_argument("--start-at", default=None, metavar="TIME",
                   help="wall-clock time (Unix seconds or ISO 8601 with a zone) at which a paced "
                   "file source plays its first frame; give every camera host the same one "
                   "(default: the site's start_at)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from darkpath.edge.pipeline import EdgeConfigError
    from darkpath.edge.service import EdgeService
    from darkpath.schemas.config import parse_start_at

    site = site_or_exit(args.site, cameras=[args.camera])
    try:
        start_at = parse_start_at(args.start_at) if args.start_at is not None else None
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    try:
        service = EdgeService(site, args.camera, args.id, exit_at_end=args.exit_at_end,
                              start_at=start_at)
    except EdgeConfigError as exc:
        raise CommandError(f"{args.site}: cameras.{args.camera}: {exc}") from None
    return service.run()
