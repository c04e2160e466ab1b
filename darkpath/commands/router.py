"""`darkpath router --site S`: a router-mode Zenoh session for development sites."""

from __future__ import annotations

import argparse

from darkpath.bus.acl import site_access_control
from darkpath.bus.service import Service
from darkpath.bus.session import router_listen
from darkpath.common import add_site_argument, site_or_exit


class RouterService(Service):
    """Routes for the site's clients; production sites may run the upstream zenohd instead."""

    name = "router"

    def session_overrides(self) -> dict[str, object]:
        if not self.site.zenoh.secured:
            self.log.warning("INSECURE: no site credentials; anyone who reaches %s may publish "
                             "(`darkpath secure init --site SITE`)", ", ".join(self.site.zenoh.router_listen))
        acl = site_access_control(self.site) if self.site.zenoh.secured else None
        return {"mode": "router", "connect": [], "listen": router_listen(self.site.zenoh),
                "access_control": acl}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("router", help="run a router-mode Zenoh session for the site")
    add_site_argument(p)
    p.add_argument("--listen", action="append",
                   help="endpoint(s) to listen on (repeatable; default: zenoh.router_listen, else the "
                   "listen endpoints of zenoh.config_file, else tcp/127.0.0.1:7447)")
    p.add_argument("--id", default=None, help="instance id (default host-pid)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    site = site_or_exit(args.site, cameras=())
    if args.listen:
        site.zenoh.router_listen = args.listen
    return RouterService(site, args.id).run()
