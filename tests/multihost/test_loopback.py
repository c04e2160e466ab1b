"""Several hosts' behaviour on one (loopback): where the router listens, an edge started
before anyone listens, an edge restart (a new epoch) and a router restart (connection state,
the backlog sent on return). Real processes and sessions on 127.0.0.1."""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from darkpath.bus.session import open_session, router_listen
from darkpath.commands.status import live_services
from darkpath.launcher import free_port
from darkpath.schemas import keys
from darkpath.schemas.codec import decode
from darkpath.schemas.config import ZenohConfig, load_site
from darkpath.schemas.models import BlobBatch, ServiceStatus
from tests.multihost.scene import camera, write_site, write_video
from tests.services.procs import Proc, live_names, wait_for

SITE = "hosts"


class Blobs:
    """Every BlobBatch seen on the site, as (camera, epoch, seq, arrival)."""

    def __init__(self, site_file: Path) -> None:
        self.rows: list[tuple[str, int, int, float]] = []
        self.lock = threading.Lock()
        self.session = open_session(load_site(site_file, cameras=()).zenoh)
        self.sub = self.session.declare_subscriber(keys.all_blobs(SITE), self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        b = decode(sample.payload.to_bytes(), BlobBatch)
        with self.lock:
            self.rows.append((b.camera, b.epoch, b.seq, time.monotonic()))

    def seen(self) -> list[tuple[str, int, int, float]]:
        with self.lock:
            return list(self.rows)

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


def status_of(site_file: Path, service: str, inst: str) -> ServiceStatus | None:
    for r in live_services(load_site(site_file, cameras=()), 1.5):
        if (r["service"], r["id"]) == (service, inst) and isinstance(r["status"], ServiceStatus):
            return r["status"]
    return None


@pytest.fixture()
def hosts(tmp_path: Path) -> Iterator[tuple[Path, Path]]:
    """(core site file, camera host's site file) on a free loopback port."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    video = write_video(tmp_path / "cam0" / "cam0.avi")
    core = write_site(tmp_path / "core" / "site.yaml", SITE, [ep], with_map=True, router_listen=[ep])
    cam = write_site(tmp_path / "cam0" / "site.yaml", SITE, [ep],
                     cameras={"cam0": camera(str(video))})
    yield core, cam


def test_router_listens_where_its_config_file_says(tmp_path: Path) -> None:
    port = free_port()
    json5 = tmp_path / "core" / "zenoh-router.json5"
    json5.parent.mkdir(parents=True)
    json5.write_text(f'{{mode: "router", listen: {{endpoints: ["tcp/127.0.0.1:{port}"]}},\n'
                     ' scouting: {multicast: {enabled: false}}}\n')
    core = write_site(tmp_path / "core" / "site.yaml", SITE, [], config_file=str(json5))
    client = write_site(tmp_path / "cam0" / "site.yaml", SITE, [f"tcp/127.0.0.1:{port}"])
    zc = load_site(core, cameras=()).zenoh
    assert router_listen(zc) == [f"tcp/127.0.0.1:{port}"]
    assert router_listen(ZenohConfig(router_listen=["tcp/127.0.0.1:9"], config_file=json5)) == [
        "tcp/127.0.0.1:9"]
    assert router_listen(ZenohConfig()) == ["tcp/127.0.0.1:7447"]
    router = Proc(["darkpath", "router", "--site", str(core), "--id", "main"])
    try:
        assert wait_for(lambda: "router/main" in live_names(client), 20), router.output
    finally:
        router.stop()


def test_edge_started_before_anyone_listens_is_held_then_sent(hosts: tuple[Path, Path]) -> None:
    core, cam = hosts
    router = Proc(["darkpath", "router", "--site", str(core), "--id", "main"])
    edge = None
    blobs = None
    try:
        assert wait_for(lambda: "router/main" in live_names(core), 20), router.output
        edge = Proc(["darkpath", "edge", "--site", str(cam), "--camera", "cam0"])
        assert wait_for(lambda: "edge/cam0" in live_names(core), 20), edge.output
        time.sleep(2.0)  # ~30 frames with nobody subscribed
        blobs = Blobs(core)
        assert wait_for(lambda: len(blobs.seen()) >= 40, 20), edge.output
        rows = blobs.seen()
        epochs = {r[1] for r in rows}
        assert len(epochs) == 1 and next(iter(epochs)) > 0
        seqs = [r[2] for r in rows]
        n = seqs[0]  # the live batch goes first, then the n held ones, oldest first
        assert n >= 20 and seqs[1:n + 1] == list(range(n)), seqs[:n + 2]
        assert sorted(seqs) == list(range(len(seqs))), "nothing lost, nothing sent twice"
        assert seqs[n + 1:] == list(range(n + 1, len(seqs))), "then in order"
        st = status_of(core, "edge", "cam0")
        assert st is not None and st.counters.get("backlog_sent", 0) >= 20
        assert st.connection == "connected" and st.epoch == rows[0][1]

        # a restart: a new epoch whose seq starts again at 0
        first_epoch = rows[0][1]
        edge.stop()
        edge = Proc(["darkpath", "edge", "--site", str(cam), "--camera", "cam0"])
        assert wait_for(lambda: any(r[1] != first_epoch for r in blobs.seen()), 20), edge.output
        new = [r for r in blobs.seen() if r[1] != first_epoch]
        assert len({r[1] for r in new}) == 1 and new[0][2] == 0
    finally:
        if blobs is not None:
            blobs.close()
        if edge is not None:
            edge.stop()
        router.stop()


def test_router_restart_is_shown_logged_once_and_absorbed(hosts: tuple[Path, Path]) -> None:
    core, cam = hosts
    router = Proc(["darkpath", "router", "--site", str(core), "--id", "main"])
    edge = None
    blobs = None
    try:
        assert wait_for(lambda: "router/main" in live_names(core), 20), router.output
        blobs = Blobs(core)
        edge = Proc(["darkpath", "edge", "--site", str(cam), "--camera", "cam0"])
        assert wait_for(lambda: len(blobs.seen()) >= 15, 20), edge.output
        router.p.send_signal(signal.SIGKILL)
        router.stop()
        down = time.monotonic()
        time.sleep(3.0)
        router = Proc(["darkpath", "router", "--site", str(core), "--id", "main"])
        assert wait_for(lambda: any(r[3] > down + 3.0 for r in blobs.seen()), 20), edge.output
        time.sleep(1.0)
        rows = blobs.seen()
        seqs = sorted({r[2] for r in rows})
        lost = (seqs[-1] - seqs[0] + 1) - len(seqs)
        assert lost <= 3, f"{lost} batches lost across a 3 s router outage"
        st = status_of(core, "edge", "cam0")
        assert st is not None and st.connection == "connected"
        assert st.connection_since > time.time() - (time.monotonic() - down) + 2.5
        assert st.counters.get("connection.disconnected") == 1
        assert st.counters.get("backlog_sent", 0) >= 30
        assert edge.output.count("lost the router") == 1, edge.output
    finally:
        if blobs is not None:
            blobs.close()
        if edge is not None:
            edge.stop()
        router.stop()


def test_clock_offsets_against_fusion() -> None:
    """A host's clock offset: its status's send time against the arrival here, minus fusion's."""
    from darkpath.commands.status import clock_offsets

    fusion, cam0, cam1 = ("fusion", "main"), ("edge", "cam0"), ("edge", "cam1")
    # this host's clock is 100 s off everyone's; cam0's host is 0.25 s ahead of fusion's
    sent = {fusion: 1000.0, cam0: 1000.25 + 0.5, cam1: 1000.0 + 0.5}
    received = {fusion: 1100.002, cam0: 1100.502, cam1: 1100.503}
    got = clock_offsets(sent, received, fusion)
    assert got[fusion] == 0.0
    assert abs(got[cam0] - 0.25) < 1e-9 and abs(got[cam1] + 0.001) < 1e-9
    assert clock_offsets({cam0: 1.0}, {cam0: 1.0}, fusion) == {}
