"""`darkpath up --site S`: start the router and every built service of a site."""

from __future__ import annotations

import argparse

from darkpath.commands.secure import init_site
from darkpath.commands.status import live_services
from darkpath.common import CommandError, add_site_argument, site_or_exit
from darkpath.launcher import Launcher, site_children


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("up", help="start the site's router and services as child processes")
    add_site_argument(p)
    p.add_argument("--no-router", action="store_true", help="use an external router (zenohd)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--insecure", action="store_true",
                   help="do not make credentials for a site without them: plain tcp, anyone who "
                        "reaches the router may publish")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    site = site_or_exit(args.site)
    if not args.insecure and not site.zenoh.secured:
        if site.zenoh.security.enabled is False:
            raise CommandError(f"{args.site}: zenoh.security.enabled is false: pass --insecure to "
                               "run a site anyone on its network can drive")
        init_site(site, [])
        print(f"[up] site {site.site}: no credentials yet; made them in {site.zenoh.security.dir} "
              "(`darkpath secure init`)", flush=True)
    if not site.zenoh.secured:
        print("[up] INSECURE: plain tcp, no access control", flush=True)
    specs, missing = site_children(site, args.site.resolve(), router=not args.no_router)
    if missing:
        print(f"[up] not built yet, not started: {', '.join(missing)}", flush=True)
    print(f"[up] site {site.site}: starting {', '.join(s.name for s in specs)}", flush=True)
    cameras = [s.name for s in specs if s.name.startswith("edge:")]
    want = {"fusion/main"} if any(s.name == "fusion" for s in specs) and cameras else set()

    def fusion_live() -> bool:
        try:
            return want <= {f"{r['service']}/{r['id']}" for r in live_services(site, 0.0)}
        except Exception:  # the router is not up yet
            return False

    # cameras on this host wait for the fusion they feed: a video would play to nobody
    return Launcher(specs, held=cameras if want else (), ready=fusion_live).run(args.duration)
