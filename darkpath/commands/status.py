"""`darkpath status --site S`: the live services (liveliness) and their last status."""

from __future__ import annotations

import argparse
import threading
import time

from darkpath.bus.session import open_session
from darkpath.common import add_site_argument, print_json, site_or_exit
from darkpath.schemas import keys
from darkpath.schemas.codec import DecodeError, decode
from darkpath.schemas.config import SiteConfig
from darkpath.schemas.models import ServiceStatus


def live_services(site: SiteConfig, wait_s: float = 1.5) -> list[dict[str, object]]:
    """[(service, id, last status or None)] for every live token on the site."""
    cfg = site.zenoh.model_copy()
    cfg.connect_timeout_ms = 3000
    statuses: dict[tuple[str, str], ServiceStatus] = {}
    lock = threading.Lock()

    def on_status(sample) -> None:
        try:
            msg = decode(sample.payload.to_bytes(), ServiceStatus)
        except DecodeError:
            return
        with lock:
            statuses[(msg.service, msg.instance)] = msg

    with open_session(cfg) as session:
        sub = session.declare_subscriber(keys.all_status(site.site), on_status)
        alive: list[tuple[str, str]] = []
        for reply in session.liveliness().get(keys.all_alive(site.site), timeout=2.0):
            if reply.ok is not None:
                parsed = keys.service_of_key(str(reply.ok.key_expr))
                if parsed:
                    alive.append(parsed)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            with lock:
                if all(a in statuses for a in alive):
                    break
            time.sleep(0.05)
        sub.undeclare()
    rows = []
    for service, inst in sorted(alive):
        st = statuses.get((service, inst))
        rows.append({"service": service, "id": inst, "status": st})
    return rows


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("status", help="list the site's live services and their last status")
    add_site_argument(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--wait", type=float, default=1.5, help="seconds to wait for status messages")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    site = site_or_exit(args.site)
    rows = live_services(site, args.wait)
    if args.json:
        print_json(rows)
        return 0
    if not rows:
        print(f"no live services on site {site.site}")
        return 1
    print(f"{'service':10} {'id':28} {'state':12} {'uptime':>8}  counters")
    for r in rows:
        st = r["status"]
        if st is None:
            print(f"{r['service']:10} {r['id']:28} {'(no status)':12}")
            continue
        assert isinstance(st, ServiceStatus)
        ctr = ", ".join(f"{k}={v}" for k, v in sorted(st.counters.items()) if v)
        print(f"{r['service']:10} {r['id']:28} {st.state:12} {st.uptime_s:7.0f}s  {ctr}")
    return 0
