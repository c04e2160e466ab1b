"""`darkpath query KEY [--param k=v]`: print the replies of any queryable as JSON."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from darkpath.bus.session import open_session
from darkpath.common import jsonable, site_or_exit
from darkpath.schemas.codec import DecodeError, decode
from darkpath.schemas.config import ZenohConfig


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("query", help="query a Zenoh key and print the replies as JSON")
    p.add_argument("key", help="key expression, e.g. darkpath/arena/tracks/**")
    p.add_argument("--param", action="append", default=[], metavar="K=V", help="query parameter")
    p.add_argument("--site", type=Path, default=os.environ.get("DARKPATH_SITE") or None,
                   help="take the Zenoh settings from this site file (default: $DARKPATH_SITE, "
                   "which deploy/systemd/darkpath.env sets)")
    p.add_argument("--connect", action="append",
                   help="router endpoint (default: the site's zenoh.connect, else tcp/127.0.0.1:7447)")
    p.add_argument("--timeout", type=float, default=3.0)
    p.set_defaults(func=run)


def selector(key: str, params: list[str]) -> str:
    for kv in params:
        if "=" not in kv:
            raise SystemExit(f"darkpath query: --param {kv!r} must be k=v")
    return key + ("?" + ";".join(params) if params else "")


def run(args: argparse.Namespace) -> int:
    zcfg = site_or_exit(Path(args.site), cameras=()).zenoh if args.site else ZenohConfig()
    if args.connect:
        zcfg.connect = args.connect
    zcfg.connect_timeout_ms = int(args.timeout * 1000)
    replies = []
    with open_session(zcfg) as session:
        for reply in session.get(selector(args.key, args.param), timeout=args.timeout):
            if reply.ok is not None:
                raw = reply.ok.payload.to_bytes()
                try:
                    body = jsonable(decode(raw))
                except DecodeError:
                    try:
                        body = json.loads(raw)
                    except ValueError:
                        body = {"raw_bytes": len(raw)}
                replies.append({"key": str(reply.ok.key_expr), "value": body})
            else:
                assert reply.err is not None  # a reply is either ok or an error
                replies.append({"error": reply.err.payload.to_bytes().decode("utf-8", "replace")})
    print(json.dumps(replies, indent=2))
    return 0 if replies else 1
