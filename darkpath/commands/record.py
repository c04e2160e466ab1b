"""`darkpath record --site S --out tracks.csv`: write confirmed tracks as the tracks CSV.

Columns ``t,track_id,x,y,role`` — the format `darkpath score` reads. The role is the scorer's
latest for the track (from ``darkpath/<site>/scores``), ``unknown`` until it has one. Tracks
that have gone unseen for more than schemas.tracks.TRACK_FRESH_S (coasting on prediction alone) are not
written.
"""

from __future__ import annotations

import argparse
import signal
import threading
import time
from pathlib import Path

from darkpath.bus.session import open_session
from darkpath.common import add_site_argument, site_or_exit
from darkpath.monitor import SiteMonitor
from darkpath.schemas import keys


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record confirmed tracks to a CSV (t,track_id,x,y,role)")
    add_site_argument(p)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    site = site_or_exit(args.site, cameras=())
    stop = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.set())
    mon = SiteMonitor(site, tracks_csv=args.out)
    with open_session(site.zenoh) as session:
        mon.start(session)
        print(f"recording {keys.tracks(site.site)} to {args.out} (Ctrl-C stops)", flush=True)
        end = None if args.duration is None else time.monotonic() + args.duration
        while not stop.is_set() and (end is None or time.monotonic() < end):
            stop.wait(0.2)
        mon.stop()
    print(f"wrote {mon.rows} rows from {mon.track_sets} track sets "
          f"({mon.invalid} invalid messages dropped)")
    return 0
