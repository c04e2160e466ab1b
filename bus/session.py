"""Open a Zenoh session from the site configuration."""

from __future__ import annotations

import json
from typing import Any, Literal

import zenoh

from darkpath.bus import credentials
from darkpath.schemas.config import ZenohConfig

Mode = Literal["client", "peer", "router"]
DEFAULT_IDENTITY = "operator"


def as_tls(endpoints: list[str]) -> list[str]:
    """With the site's certificates every tcp endpoint is served over TLS at the same address."""
    return ["tls/" + e.removeprefix("tcp/") if e.startswith("tcp/") else e for e in endpoints]
ONE_HOST_LISTEN = ["tcp/127.0.0.1:7447"]


def zenoh_config(
    cfg: ZenohConfig,
    *,
    mode: Mode | None = None,
    connect: list[str] | None = None,
    listen: list[str] | None = None,
    identity: str | None = None,
    access_control: dict[str, Any] | None = None,
) -> zenoh.Config:
    """A zenoh.Config: the optional JSON5 file first, then the site's settings on top."""
    conf = zenoh.Config.from_file(str(cfg.config_file)) if cfg.config_file else zenoh.Config()
    the_mode = mode or cfg.mode
    conf.insert_json5("mode", json.dumps(the_mode))
    endpoints = connect if connect is not None else ([] if the_mode == "router" else cfg.connect)
    listening = listen if listen is not None else cfg.listen
    if cfg.secured:
        endpoints, listening = as_tls(endpoints), as_tls(listening)
    set_endpoints(conf, the_mode, endpoints, listening)
    conf.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast_scouting))
    if the_mode != "router":
        conf.insert_json5("connect/timeout_ms", json.dumps(cfg.connect_timeout_ms))
        set_reconnect(conf, cfg.reconnect_ms)
    if cfg.secured:
        name = "router" if the_mode == "router" else identity or cfg.security.identity or DEFAULT_IDENTITY
        set_site_credentials(conf, cfg, name, the_mode == "router")
        if the_mode == "router" and access_control is not None:
            conf.insert_json5("access_control", json.dumps(access_control))
    elif cfg.tls is not None:
        set_tls(conf, cfg, the_mode == "router")
    if cfg.auth is not None:
        set_auth(conf, cfg, the_mode == "router")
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


def set_endpoints(conf: zenoh.Config, mode: Mode, connect: list[str], listen: list[str]) -> None:
    """Where to connect and listen. A client listens nowhere unless told to: a shared JSON5 file
    written for the router must not make every client bind the router's port."""
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    if listen or mode == "client":
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    if mode != "router":
        conf.insert_json5("access_control/enabled", "false")


def set_reconnect(conf: zenoh.Config, period_ms: int) -> None:
    """Retry the router every ``period_ms`` at most, so a client is back soon after it returns."""
    retry = {"period_init_ms": min(100, period_ms), "period_max_ms": period_ms,
             "period_increase_factor": 2}
    conf.insert_json5("connect/retry", json.dumps(retry))


def set_site_credentials(conf: zenoh.Config, cfg: ZenohConfig, name: str, router: bool) -> None:
    """Mutual TLS with the site CA and ``name``'s certificate (its common name is its identity)."""
    ident = credentials.identity(cfg.security.dir, name)
    side = "listen" if router else "connect"
    tls = {
        "root_ca_certificate": str(credentials.ca_certificate(cfg.security.dir)),
        f"{side}_certificate": str(ident.certificate),
        f"{side}_private_key": str(ident.private_key),
        "enable_mtls": True,
    }
    for k, v in tls.items():
        conf.insert_json5(f"transport/link/tls/{k}", json.dumps(v))


def set_tls(conf: zenoh.Config, cfg: ZenohConfig, router: bool) -> None:
    tls = cfg.tls
    assert tls is not None
    conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(tls.root_ca_certificate)))
    side = "listen" if router else "connect"
    if tls.certificate is not None:
        conf.insert_json5(f"transport/link/tls/{side}_certificate", json.dumps(str(tls.certificate)))
    if tls.private_key is not None:
        conf.insert_json5(f"transport/link/tls/{side}_private_key", json.dumps(str(tls.private_key)))
    conf.insert_json5("transport/link/tls/enable_mtls", json.dumps(tls.enable_mtls))


def set_auth(conf: zenoh.Config, cfg: ZenohConfig, router: bool) -> None:
    auth = cfg.auth
    assert auth is not None
    if auth.user is not None:
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(auth.user))
    if auth.password is not None:
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(auth.password))
    if auth.dictionary_file is not None and router:
        conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(auth.dictionary_file)))


def open_session(cfg: ZenohConfig, **overrides: Any) -> zenoh.Session:
    return zenoh.open(zenoh_config(cfg, **overrides))
