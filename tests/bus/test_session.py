"""Session configs: clients never take the router's listen endpoints; secured sessions use TLS."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import zenoh

from darkpath.bus.session import zenoh_config
from darkpath.schemas.config import ZenohConfig, load_site
from tests.conftest import ROOT
from tests.faults.harness import secure_site


def get(conf: zenoh.Config, key: str) -> Any:
    return json.loads(conf.get_json(key))


def test_a_client_does_not_listen_where_the_shared_router_file_says() -> None:
    cfg = ZenohConfig(config_file=ROOT / "deploy" / "zenoh-router.json5")
    client = zenoh_config(cfg, mode="client")
    assert get(client, "listen/endpoints") in ([], {"router": [], "peer": [], "client": []})
    assert get(client, "mode") == "client"
    assert get(client, "connect/retry")["period_max_ms"] == cfg.reconnect_ms
    router = zenoh_config(cfg, mode="router", connect=[], listen=["tcp/127.0.0.1:7999"])
    assert get(router, "listen/endpoints") == ["tcp/127.0.0.1:7999"]


def test_a_secured_site_uses_mutual_tls_with_its_identity(tmp_path: Path) -> None:
    site = load_site(secure_site(tmp_path / "s"))
    conf = zenoh_config(site.zenoh, identity="camera-c0")
    assert all(e.startswith("tls/") for e in get(conf, "connect/endpoints"))
    tls = get(conf, "transport/link/tls")
    assert tls["enable_mtls"] and tls["connect_certificate"].endswith("camera-c0.pem")
    router = zenoh_config(site.zenoh, mode="router", connect=[], listen=site.zenoh.router_listen,
                          access_control={"enabled": True, "default_permission": "deny"})
    assert get(router, "transport/link/tls")["listen_certificate"].endswith("router.pem")
    assert get(router, "access_control")["default_permission"] == "deny"
