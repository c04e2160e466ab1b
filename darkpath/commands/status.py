"""`darkpath status --site S`: the live services (liveliness), their last status, their
connection to the router and each camera host's clock offset against fusion's."""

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


def clock_offsets(sent: dict[tuple[str, str], float], received: dict[tuple[str, str], float],
                  reference: tuple[str, str]) -> dict[tuple[str, str], float]:
    """Each sender's clock minus the ``reference`` sender's, seconds: a status's send time (its
    sender's clock) against when it arrived here (this host's clock), so this host's own
    offset cancels; what is left is the difference of the two messages' delays."""
    if reference not in sent:
        return {}
    ref = sent[reference] - received[reference]
    return {k: (sent[k] - received[k]) - ref for k in sent}


def live_services(site: SiteConfig, wait_s: float = 1.5) -> list[dict[str, object]]:
    """[(service, id, last status or None, clock offset against fusion's or None)] for every
    live token on the site."""
    cfg = site.zenoh.model_copy()
    cfg.connect_timeout_ms = 3000
    statuses: dict[tuple[str, str], ServiceStatus] = {}
    received: dict[tuple[str, str], float] = {}
    lock = threading.Lock()

    def on_status(sample) -> None:
        try:
            msg = decode(sample.payload.to_bytes(), ServiceStatus)
        except DecodeError:
            return
        with lock:
            statuses[(msg.service, msg.instance)] = msg
            received[(msg.service, msg.instance)] = time.time()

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
    with lock:
        sent = {k: st.t for k, st in statuses.items()}
        fusion = next((k for k in sorted(sent) if k[0] == "fusion"), ("fusion", "main"))
        offsets = clock_offsets(sent, dict(received), fusion)
    rows: list[dict[str, object]] = []
    for service, inst in sorted(alive):
        st = statuses.get((service, inst))
        rows.append({"service": service, "id": inst, "status": st,
                     "clock_offset_s": offsets.get((service, inst))})
    return rows


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("status", help="list the site's live services and their last status")
    add_site_argument(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--wait", type=float, default=1.5, help="seconds to wait for status messages")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    site = site_or_exit(args.site, cameras=())
    rows = live_services(site, args.wait)
    if args.json:
        print_json(rows)
        return 0
    if not rows:
        print(f"no live services on site {site.site}")
        return 1
    print(f"{'service':10} {'id':28} {'state':12} {'connection':24} {'offset':>8} {'uptime':>8}  "
          "counters")
    for r in rows:
        st = r["status"]
        if st is None:
            print(f"{r['service']:10} {r['id']:28} {'(no status)':12}")
            continue
        assert isinstance(st, ServiceStatus)
        ctr = ", ".join(f"{k}={v}" for k, v in sorted(st.counters.items()) if v)
        since = time.strftime("%H:%M:%S", time.localtime(st.connection_since))
        conn = f"{st.connection} since {since}"
        off = r["clock_offset_s"]
        off_s = f"{off * 1e3:+.0f}ms" if isinstance(off, float) else "-"
        print(f"{r['service']:10} {r['id']:28} {st.state:12} {conn:24} {off_s:>8} "
              f"{st.uptime_s:7.0f}s  {ctr}")
    return 0
