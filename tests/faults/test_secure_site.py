"""The secured site refuses strangers and keeps each identity to its own keys (real router)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
import zenoh

from darkpath.bus.credentials import camera_identity, check_identity, identity
from darkpath.bus.session import as_tls
from darkpath.schemas import keys
from darkpath.schemas.config import load_site
from tests.faults.harness import client, secure_site
from tests.services.procs import services

SITE = "t"


def bare_client(endpoints: list[str], tls: dict[str, str | bool] | None = None) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("connect/endpoints", json.dumps(endpoints))
    c.insert_json5("connect/timeout_ms", "2000")
    c.insert_json5("scouting/multicast/enabled", "false")
    for k, v in (tls or {}).items():
        c.insert_json5(f"transport/link/tls/{k}", json.dumps(v))
    return c


def test_secure_init_makes_matching_credentials(tmp_path: Path) -> None:
    site_file = secure_site(tmp_path / "site")
    site = load_site(site_file)
    folder = site.zenoh.security.dir
    assert site.zenoh.secured
    for name in ("router", "core", "bridge", "robot", "operator", "viewer", "camera-c0", "camera-c1"):
        assert check_identity(folder, name) == [], name
    assert (folder / "ca-key.pem").stat().st_mode & 0o077 == 0, "keys are private to their owner"
    zenohd = zenoh.Config.from_file(str(folder / "zenoh-router.json5"))  # what zenohd would read
    assert json.loads(zenohd.get_json("access_control"))["default_permission"] == "deny"
    # a key swapped between identities is caught
    identity(folder, "core").private_key.write_bytes(identity(folder, "viewer").private_key.read_bytes())
    assert any("is not the key" in p for p in check_identity(folder, "core"))


def test_router_refuses_strangers_and_wrong_roles(tmp_path: Path) -> None:
    site_file = secure_site(tmp_path / "site")
    site = load_site(site_file)
    folder = site.zenoh.security.dir
    tls_ep = as_tls(site.zenoh.connect)
    with services(site_file):
        # no certificate, plain tcp, a certificate from another site's CA: refused
        with pytest.raises(zenoh.ZError):
            zenoh.open(bare_client(site.zenoh.connect))
        with pytest.raises(zenoh.ZError):
            zenoh.open(bare_client(tls_ep, {"root_ca_certificate": str(folder / "ca.pem")}))
        rogue = secure_site(tmp_path / "rogue")
        rogue_dir = load_site(rogue).zenoh.security.dir
        with pytest.raises(zenoh.ZError):
            zenoh.open(bare_client(tls_ep, {
                "root_ca_certificate": str(folder / "ca.pem"),
                "connect_certificate": str(rogue_dir / "operator.pem"),
                "connect_private_key": str(rogue_dir / "operator-key.pem"), "enable_mtls": True}))
        probes: list[str] = []

        def on_any(sample: zenoh.Sample) -> None:
            if sample.payload.to_bytes() == b"probe":
                probes.append(str(sample.key_expr))

        with client(site, "operator") as op:
            sub = op.declare_subscriber(f"{keys.site_root(SITE)}/**", on_any)
            goal = op.declare_subscriber("goal_pose", on_any)
            time.sleep(0.5)
            attempts = [
                (camera_identity("c0"), keys.blobs(SITE, "c0"), True),
                (camera_identity("c0"), keys.blobs(SITE, "c1"), False),
                (camera_identity("c0"), keys.intercept(SITE), False),
                (camera_identity("c0"), keys.roles(SITE), False),
                (camera_identity("c0"), keys.tracks(SITE), False),
                ("viewer", keys.roles(SITE), False),
                ("core", keys.roles(SITE), False),
                ("bridge", keys.intercept(SITE), False),
                ("core", keys.intercept(SITE), True),
                ("operator", keys.roles(SITE), True),
            ]
            seen = {}
            for ident, key, _ in attempts:
                with client(site, ident) as s:
                    time.sleep(0.3)
                    probes.clear()
                    s.put(key, b"probe")
                    s.put("goal_pose", b"probe")
                    time.sleep(0.4)
                    seen[(ident, key)] = key in probes
                    assert ("goal_pose" in probes) == (ident == "bridge"), f"goals from {ident}"
            sub.undeclare()
            goal.undeclare()
        assert seen == {(i, k): ok for i, k, ok in attempts}


def test_up_secures_a_site_by_default(tmp_path: Path) -> None:
    """`darkpath up` on a site without credentials makes them; its services run under the ACL
    (no crash loop), and a client without a certificate cannot connect."""
    from tests.conftest import free_port, write_minimal_site
    from tests.services.procs import Proc, live_names, wait_for

    site_file = write_minimal_site(tmp_path / "site", free_port())
    up = Proc(["darkpath", "up", "--site", str(site_file)])
    try:
        assert wait_for(lambda: (tmp_path / "site" / "secure" / "ca.pem").is_file(), 30), up.output
        assert wait_for(lambda: {"router/main", "fusion/main", "scorer/main"} <= live_names(site_file),
                        150, 0.5), up.output
        site = load_site(site_file)
        assert site.zenoh.secured
        with pytest.raises(zenoh.ZError):
            zenoh.open(bare_client(site.zenoh.connect))
        time.sleep(2.0)
        assert "exited with code" not in up.output, up.output
    finally:
        up.stop(15)
    assert "all stopped" in up.output
