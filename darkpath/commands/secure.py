"""`darkpath secure init --site S`: the site CA, a certificate per identity, the router's ACL.

Writes into the site's ``zenoh.security.dir`` (default ``secure/`` beside the site file); from
then on every service and command of the site uses mutual TLS with its own identity and the
router admits only the site's certificates, each to its own keys (bus/acl.py).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from darkpath.bus import credentials
from darkpath.bus.acl import site_access_control
from darkpath.bus.session import as_tls
from darkpath.common import CommandError, add_site_argument
from darkpath.schemas.config import SiteConfig, load_site

LOOPBACK = ["127.0.0.1", "localhost"]


def router_hosts(site: SiteConfig, extra: list[str]) -> list[str]:
    """Names the router's certificate must carry: loopback, its listen addresses, ``extra``."""
    hosts = list(LOOPBACK)
    for e in [*site.zenoh.router_listen, *site.zenoh.connect]:
        host = e.split("/", 1)[-1].rsplit(":", 1)[0].strip("[]")
        if host and host not in ("0.0.0.0", "::"):
            hosts.append(host)
    return list(dict.fromkeys([*hosts, *extra]))


def init_site(site: SiteConfig, hosts: list[str], force: bool = False) -> list[credentials.Identity]:
    """Create (or complete) the site's credentials; an existing CA is kept unless ``force``."""
    folder = site.zenoh.security.dir
    folder.mkdir(parents=True, exist_ok=True)
    os.chmod(folder, 0o700)
    if force or not credentials.ca_certificate(folder).is_file():
        ca = credentials.make_ca(folder, site.site)
    else:
        ca = credentials.load_ca(folder)
    names = [*credentials.ROLES, *(credentials.camera_identity(c) for c in site.cameras)]
    made = [credentials.issue(folder, site.site, credentials.ROUTER, ca, router_hosts(site, hosts))]
    made += [credentials.issue(folder, site.site, n, ca, [n]) for n in names]
    write_zenohd_config(site, folder / "zenoh-router.json5")
    return made


def write_zenohd_config(site: SiteConfig, path: Path) -> None:
    """The same router for the upstream zenohd: TLS with the site CA and the site's ACL."""
    folder = site.zenoh.security.dir
    router = credentials.identity(folder, credentials.ROUTER)
    conf = {
        "mode": "router",
        "listen": {"endpoints": as_tls(site.zenoh.router_listen)},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"tls": {
            "root_ca_certificate": str(credentials.ca_certificate(folder)),
            "listen_certificate": str(router.certificate),
            "listen_private_key": str(router.private_key),
            "enable_mtls": True,
        }}},
        "access_control": site_access_control(site),
    }
    header = f"// written by `darkpath secure init` for site {site.site}: `zenohd -c {path.name}`\n"
    path.write_text(header + json.dumps(conf, indent=2) + "\n")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("secure", help="site credentials: `secure init` makes the CA, certificates, ACL")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    init = verbs.add_parser("init", help="make the site CA, one certificate per identity, the ACL")
    add_site_argument(init)
    init.add_argument("--host", action="append", default=[],
                      help="a name or IP the router is reached by (repeatable; loopback and the "
                           "site's endpoints are always included)")
    init.add_argument("--force", action="store_true", help="replace the site CA too")
    init.set_defaults(func=run_init)


def run_init(args: argparse.Namespace) -> int:
    site = load_site(args.site, check_files=False)
    if site.zenoh.security.enabled is False:
        raise CommandError(f"{args.site}: zenoh.security.enabled is false; remove it to secure the site")
    made = init_site(site, args.host, args.force)
    folder = site.zenoh.security.dir
    print(f"site {site.site}: credentials in {folder}")
    for ident in made:
        print(f"  {ident.name}: {ident.certificate.name} {ident.private_key.name}")
    print(f"  zenohd: {folder / 'zenoh-router.json5'}")
    print(f"copy ca.pem and each host's own <identity>.pem/-key.pem to it; keep {folder / 'ca-key.pem'} "
          "off the site's hosts")
    return 0
