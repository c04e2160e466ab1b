"""`darkpath record --site S --out tracks.csv`: write confirmed tracks as the tracks CSV.

Columns ``t,track_id,x,y,role`` — the format `darkpath score` reads. The role is the scorer's
latest for the track (from ``darkpath/<site>/scores``), ``unknown`` until it has one. Tracks
that have gone unseen for more than COAST_S (coasting on prediction alone) are not written.
"""

from __future__ import annotations

import argparse
import csv
import signal
import threading
import time
from pathlib import Path

import zenoh

from bus.session import open_session
from darkpath.common import add_site_argument, site_or_exit
from schemas import keys
from schemas.codec import DecodeError, decode
from schemas.models import TRACK_CONFIRMED, ScoreSet, TrackSet

COAST_S = 0.5  # a confirmed track unseen for longer is coasting, not recorded


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record confirmed tracks to a CSV (t,track_id,x,y,role)")
    add_site_argument(p)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    site = site_or_exit(args.site)
    roles: dict[int, str] = {}
    lock = threading.Lock()
    stop = threading.Event()
    counts = {"rows": 0, "invalid": 0, "sets": 0}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fh = args.out.open("w", newline="")
    writer = csv.writer(fh)
    writer.writerow(["t", "track_id", "x", "y", "role"])

    def on_scores(sample: zenoh.Sample) -> None:
        try:
            msg = decode(sample.payload.to_bytes(), ScoreSet)
        except DecodeError:
            counts["invalid"] += 1
            return
        with lock:
            roles.update({s.track_id: s.role for s in msg.scores})

    def on_tracks(sample: zenoh.Sample) -> None:
        try:
            ts = decode(sample.payload.to_bytes(), TrackSet)
        except DecodeError:
            counts["invalid"] += 1
            return
        with lock:
            counts["sets"] += 1
            for i in range(len(ts)):
                if ts.status[i] != TRACK_CONFIRMED or ts.t - ts.last_update[i] > COAST_S:
                    continue
                tid = int(ts.ids[i])
                writer.writerow([f"{ts.t:.3f}", tid, f"{ts.mean[i, 0]:.3f}",
                                 f"{ts.mean[i, 1]:.3f}", roles.get(tid, "unknown")])
                counts["rows"] += 1

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.set())
    with open_session(site.zenoh) as session:
        subs = [session.declare_subscriber(keys.scores(site.site), on_scores),
                session.declare_subscriber(keys.tracks(site.site), on_tracks)]
        print(f"recording {keys.tracks(site.site)} to {args.out} (Ctrl-C stops)", flush=True)
        end = None if args.duration is None else time.monotonic() + args.duration
        while not stop.is_set() and (end is None or time.monotonic() < end):
            stop.wait(0.2)
        for s in subs:
            s.undeclare()
    with lock:
        fh.close()
    print(f"wrote {counts['rows']} rows from {counts['sets']} track sets "
          f"({counts['invalid']} invalid messages dropped)")
    return 0
