"""`darkpath console --site S`: the operator's web page (console/service.py).

``--add-user NAME --role operator|viewer`` stores a scrypt hash of a password (asked twice, or
one line on stdin with ``--password-stdin``) under ``console.users`` of the site file, keeping
its comments and layout; ``--remove-user NAME`` deletes one.
"""

from __future__ import annotations

import argparse
import getpass
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from darkpath.common import CommandError, add_site_argument, site_or_exit

if TYPE_CHECKING:
    from ruamel.yaml.comments import CommentedMap


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("console", help="serve the operator's web console (live map, alerts, roles)")
    add_site_argument(p)
    p.add_argument("--id", default="main", help="instance id")
    p.add_argument("--port", type=int, default=None, help="override console.port (0: any free port)")
    p.add_argument("--add-user", metavar="NAME", help="add or change a web login in the site file")
    p.add_argument("--role", choices=["operator", "viewer"], help="the new login's role")
    p.add_argument("--password-stdin", action="store_true", help="read the password from stdin")
    p.add_argument("--remove-user", metavar="NAME", help="delete a web login from the site file")
    p.set_defaults(func=run)


def add_user(site_path: Path, name: str, role: str, password: str) -> None:
    from darkpath.console.accounts import hash_password
    from darkpath.schemas.keys import check_name
    from darkpath.siteedit import edit_site, section

    check_name(name, "console user")
    hashed = hash_password(password)

    def change(data: CommentedMap) -> None:
        section(data, "console", "users")[name] = {"role": role, "password_scrypt": hashed}

    edit_site(site_path, change)


def run(args: argparse.Namespace) -> int:
    from darkpath.console.accounts import AccountError
    from darkpath.schemas.keys import KeyNameError

    if args.add_user or args.remove_user:
        site_or_exit(args.site)  # a file that does not validate is not edited
        if args.remove_user:
            from darkpath.siteedit import edit_site, section

            def drop(data: CommentedMap) -> None:
                users = section(data, "console", "users")
                if args.remove_user not in users:
                    raise CommandError(f"{args.site}: no console user {args.remove_user!r}")
                del users[args.remove_user]

            edit_site(args.site, drop)
            print(f"removed console user {args.remove_user} from {args.site}")
            return 0
        if args.role is None:
            raise CommandError("--add-user needs --role operator or --role viewer")
        if args.password_stdin:
            password = sys.stdin.readline().rstrip("\n")
        else:
            password = getpass.getpass(f"password for {args.add_user}: ")
            if getpass.getpass("again: ") != password:
                raise CommandError("the two passwords differ")
        try:
            add_user(args.site, args.add_user, args.role, password)
        except (AccountError, KeyNameError) as exc:
            raise CommandError(str(exc)) from None
        site_or_exit(args.site)
        print(f"console user {args.add_user} ({args.role}) written to {args.site}")
        return 0
    from darkpath.console.service import ConsoleService

    site = site_or_exit(args.site)
    if args.port is not None:
        site.console.port = args.port
    if not site.console.users:
        raise CommandError(f"{args.site}: no console users; add one with "
                           f"`darkpath console --site {args.site} --add-user NAME --role operator`")
    return ConsoleService(site, args.id, on_ready=lambda url: print(f"console at {url}", flush=True)).run()
