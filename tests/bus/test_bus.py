"""The Zenoh runtime over real sessions on 127.0.0.1 (router-mode Python session, no scouting)."""

from __future__ import annotations

import asyncio
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import zenoh

from darkpath.bus.bridge import Bridge
from darkpath.bus.session import open_session
from darkpath.commands.status import live_services
from darkpath.schemas import keys
from darkpath.schemas.codec import decode, encode
from darkpath.schemas.config import load_site
from darkpath.schemas.models import BlobBatch, ServiceStatus, TrackSet
from tests.conftest import ROOT
from tests.services.procs import live_names, wait_for

PY = [sys.executable, "-m"]


def names(site_file: Path) -> set[str]:
    """Live service names (without ids), or nothing while the router is not reachable yet."""
    return {n.split("/")[0] for n in live_names(site_file)}


def spawn(args: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*PY, *args], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def stop(p: subprocess.Popen[str]) -> str:
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    return p.stdout.read() if p.stdout else ""


@pytest.fixture()
def router(site_file: Path) -> Iterator[subprocess.Popen[str]]:
    p = spawn(["darkpath", "router", "--site", str(site_file), "--id", "main"])
    assert wait_for(lambda: "router" in names(site_file), 15)
    yield p
    stop(p)


@pytest.fixture()
def echo(site_file: Path, router: subprocess.Popen[str]) -> Iterator[subprocess.Popen[str]]:
    p = spawn(["tests.bus.echo_service", str(site_file), "e1"])
    assert wait_for(lambda: "echo" in names(site_file), 15)
    yield p
    stop(p)


def test_two_processes_exchange_messages(site_file: Path, echo: subprocess.Popen[str]) -> None:
    site = load_site(site_file)
    got: list[int] = []
    lock = threading.Lock()

    def on_tracks(sample: zenoh.Sample) -> None:
        with lock:
            got.append(decode(sample.payload.to_bytes(), TrackSet).seq)

    with open_session(site.zenoh) as session:
        sub = session.declare_subscriber(keys.tracks(site.site), on_tracks)
        time.sleep(0.3)
        key = keys.blobs(site.site, "cam0")
        for seq in range(20):
            batch = BlobBatch(site=site.site, camera="cam0", seq=seq, t=seq / 15, image_size=(640, 480),
                              ground_xy=np.zeros((1, 2)), bbox=np.zeros((1, 4)), foot_px=np.zeros((1, 2)),
                              area_px=np.ones(1), area_m2=np.ones(1), marker=np.zeros(1))
            session.put(key, encode(batch))
        for junk in (b"", b"\xc1", b"not msgpack at all"):
            session.put(key, junk)
        assert wait_for(lambda: len(got) >= 20, 10)
        sub.undeclare()
    assert sorted(got) == list(range(20))
    rows = [r for r in live_services(site, 2.5) if r["service"] == "echo"]
    assert rows
    status = rows[0]["status"]
    assert isinstance(status, ServiceStatus)
    counters = status.counters
    assert counters["invalid"] == 3 and counters["in.blobs"] == 20
    assert echo.poll() is None, "malformed messages must not stop the service"


def test_killed_service_token_disappears(site_file: Path, echo: subprocess.Popen[str]) -> None:
    site = load_site(site_file)
    gone = threading.Event()

    def on_token(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE and "echo" in str(sample.key_expr):
            gone.set()

    with open_session(site.zenoh) as session:
        sub = session.liveliness().declare_subscriber(keys.all_alive(site.site), on_token, history=True)
        time.sleep(0.2)
        t0 = time.monotonic()
        echo.kill()
        assert gone.wait(2.0), "token not deleted within 2 s"
        elapsed = time.monotonic() - t0
        sub.undeclare()
    assert elapsed < 2.0
    assert "echo" not in names(site_file)


def test_service_stops_cleanly_on_sigterm(echo: subprocess.Popen[str]) -> None:
    t0 = time.monotonic()
    echo.send_signal(signal.SIGTERM)
    code = echo.wait(5)
    assert code == 0
    assert time.monotonic() - t0 < 2.0
    out = echo.stdout.read() if echo.stdout else ""
    assert "stopped" in out


def test_up_restarts_a_killed_child(site_file: Path) -> None:
    p = subprocess.Popen([*PY, "darkpath", "up", "--site", str(site_file)], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    stdout = p.stdout
    assert stdout is not None
    reader = threading.Thread(target=lambda: lines.extend(iter(stdout.readline, "")), daemon=True)
    reader.start()
    try:
        assert wait_for(lambda: "router" in names(site_file), 15)
        pid = next(int(ln.split("pid ")[1].rstrip(")\n")) for ln in lines if "started router" in ln)
        subprocess.run(["kill", "-9", str(pid)], check=True)
        assert wait_for(lambda: any("router exited" in ln for ln in lines), 5)
        assert wait_for(lambda: sum("started router" in ln for ln in lines) >= 2, 10)
        assert wait_for(lambda: "router" in names(site_file), 15)
    finally:
        p.send_signal(signal.SIGINT)
        p.wait(10)
        reader.join(2)
    assert any("all stopped" in ln for ln in lines)


def test_bridge_wakes_once_per_burst_and_counts_drops() -> None:
    async def scenario() -> tuple[int, int, int, int]:
        loop = asyncio.get_running_loop()
        bridge: Bridge[int] = Bridge(loop, maxlen=100)

        def feed() -> None:
            for i in range(150):
                bridge(i)

        t = threading.Thread(target=feed)
        t.start()
        t.join()
        items = await bridge.get_batch(timeout=1.0)
        return len(items), bridge.dropped, bridge.wake_requests, bridge.received

    n, dropped, wakes, received = asyncio.run(scenario())
    assert n == 100 and received == 100 and dropped == 50
    assert wakes == 1, "150 items in one burst must wake the loop once"


def test_bridge_intake_is_fair_and_bounded_in_bytes() -> None:
    """A flooding key fills only its share of the byte budget; a quiet key loses nothing and is
    served round-robin, not after the flood."""

    async def scenario() -> tuple[list[str], Bridge[tuple[str, int]]]:
        loop = asyncio.get_running_loop()
        bridge: Bridge[tuple[str, int]] = Bridge(loop, maxlen=100_000, key=lambda it: it[0],
                                                 size=lambda it: 100, max_bytes=10_000)

        def produce() -> None:
            for i in range(20_000):
                bridge(("flood", i))
                if i % 4000 == 0:
                    bridge(("quiet", i))

        t = threading.Thread(target=produce)
        t.start()
        t.join()
        first = await bridge.get_batch(timeout=1.0, max_items=10)
        return [k for k, _ in first], bridge

    first, bridge = asyncio.run(scenario())
    assert bridge.dropped_by_key.get("quiet", 0) == 0
    assert bridge.dropped_by_key["flood"] > 19_000
    assert bridge.buffered_bytes <= 10_000 // 2  # the flood holds at most its half
    assert first.count("quiet") == 5, f"the quiet key is served in turn: {first}"
