"""The `darkpath` command line: one sub-command per module in darkpath/commands/."""

from __future__ import annotations

import argparse
import importlib
import sys

from darkpath.common import CommandError

COMMANDS = [
    "router",
    "up",
    "status",
    "check_config",
    "secure",
    "query",
    "demo",
    "bridge",
    "fusion",
    "edge",
    "record",
    "scorer",
    "replay",
    "score",
    "visibility",
    "experiment",
    "snapshot",
    "calibrate",
    "sim",
    "evaluate",
    "console",
    "events",
    "map",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="darkpath",
        description="Covert human behaviour detection from fixed cameras over Zenoh.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"darkpath.commands.{name}").add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    from darkpath.common import setup_logging

    setup_logging(args.verbose)
    try:
        return int(args.func(args) or 0)
    except CommandError as exc:
        print(f"darkpath {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
