"""`darkpath events --site S [--since WHEN] [--until WHEN] [--kind K] [--json]`: the console's
event history (alerts, verdicts, role changes, robot goals, service restarts)."""

from __future__ import annotations

import argparse
import json
import time
from datetime import datetime

from darkpath.common import CommandError, add_site_argument, site_or_exit

UNITS = {"s": 1, "m": 60, "h": 3600, "d": 86400}


def parse_when(text: str, now: float | None = None) -> float:
    """``30m``, ``2h``, ``1d`` (ago), an ISO date/time (local), or seconds since the epoch."""
    now = time.time() if now is None else now
    t = text.strip()
    if t and t[-1] in UNITS and t[:-1].replace(".", "", 1).isdigit():
        return now - float(t[:-1]) * UNITS[t[-1]]
    try:
        return float(t)
    except ValueError:
        pass
    try:
        return datetime.fromisoformat(t).timestamp()
    except ValueError:
        raise CommandError(f"--since/--until {text!r}: use 30m, 2h, 1d, an ISO time such as "
                           "2026-05-01T14:00, or epoch seconds") from None


def add_parser(sub: argparse._SubParsersAction) -> None:
    from darkpath.console.events import KINDS

    p = sub.add_parser("events", help="list the console's event history")
    add_site_argument(p)
    p.add_argument("--since", help="30m, 2h, 1d, an ISO time or epoch seconds")
    p.add_argument("--until", help="same forms as --since")
    p.add_argument("--kind", action="append", choices=KINDS, help="only these kinds (repeatable)")
    p.add_argument("--limit", type=int, default=500)
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from darkpath.console.events import EventStore

    site = site_or_exit(args.site)
    assert site.console.events_db is not None
    try:
        store = EventStore(site.console.events_db, site.console.retention_days * 86400.0, readonly=True)
    except FileNotFoundError as exc:
        raise CommandError(str(exc)) from None
    since = parse_when(args.since) if args.since else None
    until = parse_when(args.until) if args.until else None
    rows = store.query(since, until, args.limit, tuple(args.kind) if args.kind else None)
    store.close()
    for e in reversed(rows):
        if args.json:
            print(json.dumps(e.row()))
        else:
            when = datetime.fromtimestamp(e.wall).isoformat(sep=" ", timespec="seconds")
            track = f" track {e.track_id}" if e.track_id is not None else ""
            body = ", ".join(f"{k}={v}" for k, v in e.body.items() if k not in ("trail", "evidence"))
            print(f"{when} {e.kind}{track}: {body}")
    if not args.json:
        print(f"{len(rows)} events from {site.console.events_db}")
    return 0
