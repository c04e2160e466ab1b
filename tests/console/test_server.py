"""The console's web server against hostile and mistaken browsers (real router, real console
process, a real aiohttp client on 127.0.0.1): clear errors, nothing crashes, nothing is put on
the bus; a valid operator request does go out as a RoleAssignment."""

from __future__ import annotations

import asyncio
import json
import threading
from pathlib import Path
from typing import Any

import aiohttp
import numpy as np
import pytest

from darkpath.bus.session import open_session
from darkpath.launcher import free_port
from darkpath.schemas import keys
from darkpath.schemas.codec import decode, encode
from darkpath.schemas.config import load_site
from darkpath.schemas.models import RoleAssignment, TrackSet
from tests.conftest import write_minimal_site
from tests.console.conftest import OPERATOR, VIEWER
from tests.services.procs import services, wait_for


@pytest.fixture()
def console_site(tmp_path: Path) -> tuple[Path, int]:
    import yaml

    from darkpath.commands.console import add_user

    sf = write_minimal_site(tmp_path / "site", free_port())
    port = free_port()
    data = yaml.safe_load(sf.read_text())
    data["console"] = {"port": port, "max_message_bytes": 1024}
    sf.write_text(yaml.safe_dump(data, sort_keys=False))
    add_user(sf, OPERATOR[0], "operator", OPERATOR[1])
    add_user(sf, VIEWER[0], "viewer", VIEWER[1])
    return sf, port


async def _session(base: str, user: str, password: str) -> aiohttp.ClientSession:
    s = aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True))
    r = await s.post(base + "login", data={"user": user, "password": password}, allow_redirects=False)
    assert r.status == 302, await r.text()
    return s


async def _ask(ws: aiohttp.ClientWebSocketResponse, payload: str | bytes) -> dict[str, Any]:
    await (ws.send_bytes(payload) if isinstance(payload, bytes) else ws.send_str(payload))
    while True:
        m = json.loads((await ws.receive(timeout=20)).data)
        if m["type"] in ("error", "ok", "events"):
            return m


def test_bad_input_is_refused_and_nothing_reaches_the_bus(console_site: tuple[Path, int]) -> None:
    sf, port = console_site
    site = load_site(sf)
    base = f"http://127.0.0.1:{port}/"
    got: list[RoleAssignment] = []
    console = ("console/main", ["console", "--site", str(sf), "--id", "main"])
    with services(sf, console, timeout=60.0) as procs, \
            open_session(site.zenoh) as zs:
        zs.declare_subscriber(keys.roles(site.site), lambda s: got.append(decode(s.payload.to_bytes(),
                                                                                   RoleAssignment)))
        n = 2
        ts = TrackSet(site=site.site, epoch=1, seq=0, t=1.0, ids=np.array([7, 8]),
                      status=np.ones(n, np.uint8),
                      mean=np.array([[1.0, 1.0], [3.0, 2.0]]), cov=np.tile(np.eye(2) * 0.02, (n, 1, 1)),
                      spread=np.full(n, 0.1), velocity=np.zeros((n, 2)), age=np.ones(n),
                      hits=np.full(n, 5), last_update=np.ones(n), friendly=np.zeros(n))
        stop = threading.Event()

        def feed() -> None:
            pub = zs.declare_publisher(keys.tracks(site.site))
            while not stop.wait(0.1):
                pub.put(encode(ts))

        th = threading.Thread(target=feed, daemon=True)
        th.start()

        async def scenario() -> dict[str, Any]:
            out: dict[str, Any] = {}
            async with aiohttp.ClientSession() as anon:
                out["anon_ws"] = (await anon.get(base + "ws")).status
                out["anon_events"] = (await anon.get(base + "api/events")).status
                out["anon_metrics"] = (await anon.get(base + "metrics")).status
                auth = {"Authorization": aiohttp.encode_basic_auth(*VIEWER)}
                out["basic_metrics"] = (await anon.get(base + "metrics", headers=auth)).status
            op = await _session(base, *OPERATOR)
            ws = await op.ws_connect(base + "ws")
            snap = json.loads((await ws.receive(timeout=20)).data)
            assert snap["type"] == "snapshot"
            for _ in range(200):  # until the console has seen the track set
                m = json.loads((await ws.receive(timeout=20)).data)
                if any(t["id"] == 7 for t in m.get("tracks", [])):
                    break
            r = await _ask(ws, json.dumps({"type": "set_role", "track_id": 999, "role": "guard"}))
            out["missing_track"] = r["text"]
            out["not_json"] = (await _ask(ws, "{not json"))["text"]
            out["binary"] = (await _ask(ws, b"\xff\xfe\x00"))["text"]
            out["array"] = (await _ask(ws, "[1, 2]"))["text"]
            out["bad_role"] = (await _ask(ws, json.dumps({"type": "set_role", "track_id": 7,
                                                          "role": "king"})))["text"]
            out["bad_id"] = (await _ask(ws, json.dumps({"type": "set_role", "track_id": -3,
                                                        "role": "guard"})))["text"]
            out["oversized"] = (await _ask(ws, json.dumps({"type": "events", "pad": "x" * 5000})))["text"]
            out["unknown"] = (await _ask(ws, json.dumps({"type": "shutdown"})))["text"]
            out["still_open"] = not ws.closed
            huge = await op.ws_connect(base + "ws")
            await huge.receive(timeout=20)
            await huge.send_str("x" * (2 << 20))
            closing = await huge.receive(timeout=20)
            out["huge_closes"] = closing.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED,
                                                  aiohttp.WSMsgType.ERROR)
            vw = await _session(base, *VIEWER)
            vws = await vw.ws_connect(base + "ws")
            await vws.receive(timeout=20)
            out["viewer"] = (await _ask(vws, json.dumps({"type": "set_role", "track_id": 7,
                                                         "role": "guard"})))["text"]
            out["bad_since"] = (await vw.get(base + "api/events?since=yesterday")).status
            out["none_on_bus"] = len(got)
            out["valid"] = (await _ask(ws, json.dumps({"type": "set_role", "track_id": 8,
                                                       "role": "intruder"})))["text"]
            out["events"] = (await _ask(vws, json.dumps({"type": "events", "since": None})))["events"]
            async with aiohttp.ClientSession() as guesser:
                codes = [(await guesser.post(base + "login", data={"user": "op", "password": f"guess{i}"},
                                             allow_redirects=False)).status for i in range(11)]
            out["guesses"] = codes
            for s in (op, vw):
                await s.close()
            return out

        out = asyncio.run(scenario())
        assert wait_for(lambda: len(got) == 1, 20.0)
        stop.set()
        th.join(5)
        assert procs["console/main"].p.poll() is None  # nothing crashed it
    assert out["anon_ws"] == 401 and out["anon_events"] == 401 and out["anon_metrics"] == 401
    assert out["basic_metrics"] == 200
    assert "track 999 does not exist" in out["missing_track"]
    assert "not JSON" in out["not_json"] and "not JSON" in out["binary"]
    assert "JSON object" in out["array"]
    assert "role must be one of" in out["bad_role"]
    assert "track_id must be a non-negative integer" in out["bad_id"]
    assert "over the limit of 1024" in out["oversized"]
    assert "unknown message type" in out["unknown"]
    assert out["still_open"] and out["huge_closes"]
    assert "viewers can only look" in out["viewer"]
    assert out["bad_since"] == 400
    assert out["guesses"] == [401] * 10 + [429]  # wrong logins from one address are throttled
    assert out["none_on_bus"] == 0
    assert out["valid"] == "track 8 set to intruder"
    assert got[0].track_id == 8 and got[0].role == "intruder" and got[0].site == site.site
    assert {e["kind"] for e in out["events"]} == {"role"}  # the one valid change only
