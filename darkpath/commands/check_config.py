"""`darkpath check-config SITE`: validate a site file, summarise it, and list every setting
that differs from its default.

On one host of several, ``--camera NAME`` checks only the sources of the cameras that host runs
and ``--core`` checks a core host (the map, no camera source)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel

from darkpath.checks import site_problems
from darkpath.schemas.config import ConfigError, SiteConfig, load_site, summary

HIDDEN = ("password", "password_scrypt", "private_key")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check-config", help="validate a site YAML and print a summary")
    p.add_argument("site", type=Path)
    host = p.add_mutually_exclusive_group()
    host.add_argument("--camera", action="append", metavar="NAME",
                      help="this host runs the edge of NAME (repeatable): only these cameras' "
                      "sources must exist here (default: every camera of the file)")
    host.add_argument("--core", action="store_true",
                      help="this host runs the router, fusion, scorer and bridge: the map must "
                      "be there, no camera source is checked")
    p.set_defaults(func=run)


def host_cameras(args: argparse.Namespace) -> list[str] | None:
    """The cameras whose sources this host must hold (None: all)."""
    if args.core:
        return []
    return list(args.camera) if args.camera else None


def check_host(cfg: SiteConfig, core: bool) -> None:
    """What the host's role needs beyond the schema: the core needs the map."""
    if core:
        cfg.require_map("the core (scorer)")
def _default(model: BaseModel, name: str) -> Any:
    field = type(model).model_fields[name]
    if field.default_factory is not None:
        return field.default_factory()  # type: ignore[call-arg]
    return field.default


def _plain(v: Any) -> Any:
    if isinstance(v, BaseModel):
        return {k: _plain(getattr(v, k)) for k in type(v).model_fields}
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def non_defaults(model: BaseModel, raw: dict[str, Any], prefix: str = "") -> list[tuple[str, Any, Any]]:
    """(dotted path, value, default) of every leaf setting the file (``raw``, its YAML
    mapping) sets to something other than its default, per-camera settings included; a
    required setting (no default) has default None. Values are shown as loaded (paths resolved)."""
    out: list[tuple[str, Any, Any]] = []
    for name, field in type(model).model_fields.items():
        if field.exclude or name not in raw:
            continue
        value, given = getattr(model, name), raw[name]
        path = f"{prefix}{name}"
        if isinstance(value, BaseModel) and isinstance(given, dict):
            out += non_defaults(value, given, path + ".")
        elif isinstance(value, dict) and isinstance(given, dict) and value \
                and all(isinstance(v, BaseModel) for v in value.values()):
            for key, sub in value.items():
                out += non_defaults(sub, given.get(key) or {}, f"{path}.{key}.")
        else:
            default = None if field.is_required() else _default(model, name)
            if _plain(value) != _plain(default) and given != _plain(default):
                out.append((path, value, default))
    return out


def _show(path: str, v: Any) -> str:
    if any(path.endswith(h) for h in HIDDEN):
        return "(hidden)"
    s = str(_plain(v))
    return s if len(s) <= 70 else s[:67] + "..."


def run(args: argparse.Namespace) -> int:
    try:
        cfg = load_site(args.site, cameras=host_cameras(args))
        check_host(cfg, args.core)
    except ConfigError as exc:
        print(f"{args.site}: invalid ({len(exc.problems)} problem(s))")
        print(str(exc))
        return 2
    print(summary(cfg))
    problems, notes = site_problems(cfg, map_needed=not args.camera)
    for n in notes:
        print(f"  {n}")
    if problems:
        print(f"{args.site}: invalid ({len(problems)} problem(s))")
        for p in problems:
            print(f"{args.site}: {p}")
        return 2
    changed = non_defaults(cfg, yaml.safe_load(args.site.read_text()))
    print(f"  settings not at their default ({len(changed)}):")
    for path, value, default in changed:
        was = "" if default is None else f"  (default {_show(path, default)})"
        print(f"    {path} = {_show(path, value)}{was}")
    print("ok")
    return 0
