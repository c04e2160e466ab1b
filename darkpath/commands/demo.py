"""`darkpath demo`: run the built-in default site end to end."""

from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path

import zenoh

from darkpath.commands.status import live_services
from darkpath.launcher import Launcher, site_children
from schemas.config import load_site

EXAMPLE = Path(__file__).resolve().parents[2] / "deploy" / "site.example.yaml"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the built-in demo site")
    p.add_argument("--duration", type=float, default=8.0)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    site = load_site(EXAMPLE)
    specs, missing = site_children(site, EXAMPLE)
    print(f"[demo] site {site.site}: starting {', '.join(s.name for s in specs)}")
    if missing:
        print(f"[demo] not built yet (so not part of this demo): {', '.join(missing)}")
    launcher = Launcher(specs)
    t = threading.Thread(target=launcher.run, args=(args.duration,), daemon=True)
    t.start()
    time.sleep(min(3.0, args.duration / 2))
    rows: list[dict[str, object]] = []
    for _ in range(3):
        try:
            rows = live_services(site)
            break
        except zenoh.ZError:
            time.sleep(0.5)
    for row in rows:
        st = row["status"]
        print(f"[demo] live: {row['service']}/{row['id']} {getattr(st, 'state', '(no status)')}")
    t.join()
    return 0
