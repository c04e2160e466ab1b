"""Open a Zenoh session from the site configuration."""

from __future__ import annotations

import json
from typing import Literal

import zenoh

from darkpath.schemas.config import ZenohConfig

Mode = Literal["client", "peer", "router"]
ONE_HOST_LISTEN = ["tcp/127.0.0.1:7447"]


def zenoh_config(
    cfg: ZenohConfig,
    *,
    mode: Mode | None = None,
    connect: list[str] | None = None,
    listen: list[str] | None = None,
) -> zenoh.Config:
    """A zenoh.Config: the optional JSON5 file first, then the site's settings on top."""
    conf = zenoh.Config.from_file(str(cfg.config_file)) if cfg.config_file else zenoh.Config()
    the_mode = mode or cfg.mode
    conf.insert_json5("mode", json.dumps(the_mode))
    endpoints = connect if connect is not None else ([] if the_mode == "router" else cfg.connect)
    if endpoints:
        conf.insert_json5("connect/endpoints", json.dumps(endpoints))
    listening = listen if listen is not None else cfg.listen
    if listening:
        conf.insert_json5("listen/endpoints", json.dumps(listening))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast_scouting))
    if the_mode != "router":
        conf.insert_json5("connect/timeout_ms", json.dumps(cfg.connect_timeout_ms))
    if cfg.tls is not None:
        tls = cfg.tls
        conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(tls.root_ca_certificate)))
        side = "listen" if the_mode == "router" else "connect"
        if tls.certificate is not None:
            conf.insert_json5(f"transport/link/tls/{side}_certificate", json.dumps(str(tls.certificate)))
        if tls.private_key is not None:
            conf.insert_json5(f"transport/link/tls/{side}_private_key", json.dumps(str(tls.private_key)))
        conf.insert_json5("transport/link/tls/enable_mtls", json.dumps(tls.enable_mtls))
    if cfg.auth is not None:
        auth = cfg.auth
        if auth.user is not None:
            conf.insert_json5("transport/auth/usrpwd/user", json.dumps(auth.user))
        if auth.password is not None:
            conf.insert_json5("transport/auth/usrpwd/password", json.dumps(auth.password))
        if auth.dictionary_file is not None and the_mode == "router":
            conf.insert_json5(
                "transport/auth/usrpwd/dictionary_file", json.dumps(str(auth.dictionary_file))
            )
    return conf


def _file_listen(cfg: ZenohConfig) -> list[str]:
    """The listen endpoints the Zenoh config file sets for a router ([] when it sets none)."""
    if cfg.config_file is None:
        return []
    default = zenoh.Config().get_json("listen/endpoints")
    found = zenoh.Config.from_file(str(cfg.config_file)).get_json("listen/endpoints")
    if found == default:
        return []
    value = json.loads(found)
    endpoints = value.get("router", []) if isinstance(value, dict) else value
    return [str(e) for e in endpoints]


def router_listen(cfg: ZenohConfig) -> list[str]:
    """Where `darkpath router` listens: ``zenoh.router_listen``, else the listen endpoints of
    ``zenoh.config_file``, else 127.0.0.1:7447 (a one-host site)."""
    return list(cfg.router_listen) or _file_listen(cfg) or list(ONE_HOST_LISTEN)


def open_session(cfg: ZenohConfig, **overrides: object) -> zenoh.Session:
    return zenoh.open(zenoh_config(cfg, **overrides))  # type: ignore[arg-type]
