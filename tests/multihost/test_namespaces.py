"""Several hosts for real: the router and fusion on a core namespace, one edge on each of two
camera namespaces, on a private bridge. Each test asserts what was tracked and what was lost
through one event: edges started before the core, a 5 s link cut on one camera, an edge
restart, a router down for 10 s. Skipped (with the reason) where namespaces cannot be made.

Camera i's floor is x in [10 i, 10 i + 6.4] m, so a confirmed track there is camera i tracked.
Fusion's drops are tracker.batches_in - tracker.batches_accepted from its status.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.multihost.netns import Hosts, unavailable
from tests.multihost.scene import EMPTY, FPS, camera, write_site, write_video

REASON = unavailable()
pytestmark = [pytest.mark.skipif(REASON is not None, reason=f"no network namespaces: {REASON}"),
              pytest.mark.slow, pytest.mark.timeout(240)]
SITE = "hosts"
PORT = 7447
PY = [sys.executable, "-m"]


@pytest.fixture(scope="module")
def net() -> Iterator[Hosts]:
    hosts = Hosts(2).up()
    try:
        yield hosts
    finally:
        hosts.down()


class Deployment:
    """The site files of each host, its processes and what the core saw (collect.py)."""

    def __init__(self, net: Hosts, folder: Path) -> None:
        self.net, self.folder = net, folder
        ep = f"tcp/{net.core_ip}:{PORT}"
        self.core_site = write_site(folder / "core" / "site.yaml", SITE, [ep], with_map=True,
                                    router_listen=[ep])
        self.cam_sites = []
        for i in range(len(net.cams)):
            video = write_video(folder / f"cam{i}" / f"cam{i}.avi", seed=i)
            self.cam_sites.append(write_site(folder / f"cam{i}" / "site.yaml", SITE, [ep],
                                             cameras={f"cam{i}": camera(str(video), 10.0 * i)}))
        self.start_at = time.time() + 3.0
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.seen = folder / "seen.jsonl"
        self.collect_blobs = True

    def start(self, name: str) -> float:
        """Start ``router``, ``fusion``, ``collect`` or ``cam<i>``; returns the wall time."""
        log = self.folder / f"{name}.log"
        if name.startswith("cam"):
            i = int(name[3:])
            argv = [*PY, "darkpath", "edge", "--site", str(self.cam_sites[i]), "--camera", name,
                    "--start-at", str(self.start_at)]
            ns = self.net.cams[i]
        elif name == "collect":
            argv = [*PY, "tests.multihost.collect", str(self.core_site), str(self.seen)]
            argv += [] if self.collect_blobs else ["--no-blobs"]
            ns = self.net.core
        else:
            argv = [*PY, "darkpath", name, "--site", str(self.core_site), "--id", "main"]
            ns = self.net.core
        self.procs[name] = self.net.popen(ns, argv, log)
        return time.time()

    def stop(self, name: str, sig: int = signal.SIGTERM) -> None:
        p = self.procs.pop(name)
        if p.poll() is None:
            p.send_signal(sig)
            try:
                p.wait(6)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def stop_all(self) -> None:
        for name in sorted(self.procs, key=lambda n: n == "router"):  # the router last
            self.stop(name)

    def log(self, name: str) -> str:
        path = self.folder / f"{name}.log"
        return path.read_text(errors="replace")[-3000:] if path.exists() else ""

    def rows(self, kind: str) -> list[dict]:
        if not self.seen.exists():
            return []
        out = []
        for line in self.seen.read_text().splitlines():
            try:
                row = json.loads(line)
            except ValueError:
                continue  # a line being written
            if row["k"] == kind:
                out.append(row)
        return out

    def tracked(self, cam: int, after: float = 0.0) -> list[float]:
        """Wall times of the track sets with a confirmed track on camera ``cam``'s floor."""
        lo, hi = 10.0 * cam - 0.5, 10.0 * cam + 6.9
        return [r["w"] for r in self.rows("t") if r["w"] >= after and any(lo <= x <= hi for x in r["x"])]

    def wait_tracked(self, cams: list[int], after: float, timeout: float) -> float | None:
        """The first wall time after ``after`` at which every one of ``cams`` was tracked."""
        end = time.time() + timeout
        while time.time() < end:
            firsts = [self.tracked(c, after)[:1] for c in cams]
            if all(firsts):
                return max(f[0] for f in firsts)
            time.sleep(0.2)
        return None

    def fusion_counters(self) -> dict[str, int]:
        st = [r for r in self.rows("s") if r["svc"] == "fusion"]
        return st[-1]["counters"] if st else {}

    def dropped(self) -> int:
        c = self.fusion_counters()
        return int(c.get("tracker.batches_in", 0)) - int(c.get("tracker.batches_accepted", 0))

    def lost(self, cam: str, after: float, before: float) -> int:
        """Sequence numbers the core never saw, per epoch, among batches sent in the window."""
        by_epoch: dict[int, set[int]] = {}
        for r in self.rows("b"):
            if r["cam"] == cam and after <= r["w"] <= before:
                by_epoch.setdefault(r["e"], set()).add(r["s"])
        return sum(max(s) - min(s) + 1 - len(s) for s in by_epoch.values())


@pytest.fixture()
def site(net: Hosts, tmp_path: Path) -> Iterator[Deployment]:
    d = Deployment(net, tmp_path)
    try:
        yield d
    finally:
        d.stop_all()
        for i in range(len(net.cams)):
            net.cut(i, False)


def core_up(d: Deployment) -> float:
    t = d.start("router")
    d.start("collect")  # before fusion: it sees the batches the edges held for the core
    end = time.time() + 60
    while not d.rows("ready") and time.time() < end:
        time.sleep(0.2)
    assert d.rows("ready"), d.log("collect")
    time.sleep(0.5)  # its subscription reaches the router
    d.start("fusion")
    return t


def all_up(d: Deployment) -> float:
    """Core first, then the cameras; returns when both cameras are tracked."""
    core_up(d)
    d.start("cam0")
    d.start("cam1")
    t = d.wait_tracked([0, 1], 0.0, 60)
    assert t is not None, {n: d.log(n) for n in ("router", "fusion", "cam0", "cam1", "collect")}
    return t


def test_edges_started_before_the_core_are_tracked_once_it_is_up(site: Deployment) -> None:
    site.start("cam0")
    site.start("cam1")
    time.sleep(4.0)
    up = core_up(site)
    t = site.wait_tracked([0, 1], up, 60)
    assert t is not None, {n: site.log(n) for n in ("router", "fusion", "cam0", "cam1")}
    firsts = {c: min((r["s"] for r in site.rows("b") if r["cam"] == c), default=None)
              for c in ("cam0", "cam1")}
    lost = {c: site.lost(c, 0.0, time.time()) for c in ("cam0", "cam1")}
    print(f"edges before the core: both tracked {t - up:.1f} s after the router started; "
          f"first seq seen {firsts}, lost {lost}, fusion dropped {site.dropped()}")
    assert firsts == {"cam0": 0, "cam1": 0}, "what the edges made before the core is delivered"
    assert lost == {"cam0": 0, "cam1": 0}


def test_link_cut_on_one_camera(site: Deployment) -> None:
    all_up(site)
    time.sleep(2.0)
    dropped0 = site.dropped()
    cut = time.time()
    site.net.cut(0)
    time.sleep(5.0)
    site.net.cut(0, False)
    back = time.time()
    t0 = site.wait_tracked([0], back, 15)
    time.sleep(3.0)
    cam1 = [w for w in site.tracked(1, cut) if w <= back]
    gaps = max(b - a for a, b in zip([cut, *cam1], [*cam1, back], strict=True))
    dropped = site.dropped() - dropped0
    lost = site.lost("cam0", cut - 1.0, time.time())
    c = site.fusion_counters()
    cam0 = {k: v for k, v in c.items() if k.startswith("tracker.cam0.")}
    print(f"5 s link cut on cam0: cam1's longest pause {gaps:.2f} s; cam0 tracked "
          f"{'never' if t0 is None else f'{t0 - back:.2f} s'} after the link's return; "
          f"cam0 batches lost {lost}; fusion dropped {dropped}; cam0 at fusion {cam0}; "
          f"to history {c.get('tracker.batches_to_history')} batches, "
          f"{c.get('tracker.measurements_to_history')} measurements refined a past sample")
    # the looping video has EMPTY frames with nobody in view: no track there, by construction;
    # the rest is slack for a loaded host
    nobody_s = EMPTY / FPS
    assert gaps < nobody_s + 1.0, "the other camera keeps being tracked"
    assert t0 is not None and t0 - back <= nobody_s + 1.5, "tracked soon after the link's return"
    assert lost == 0, "the cut camera's batches reach the core"
    # within the late policy (max_late_s 30 s): into the filters or the history, none dropped
    assert dropped == 0, cam0
    assert cam0.get("tracker.cam0.to_history", 0) > 0, "the backlog's oldest batches reached history"


def test_edge_restart_is_tracked_within_2_s(site: Deployment) -> None:
    all_up(site)
    time.sleep(2.0)
    old = {r["e"] for r in site.rows("b") if r["cam"] == "cam1"}
    dropped0 = site.dropped()
    site.stop("cam1")
    site.start("cam1")
    end = time.time() + 30
    first = None
    while first is None and time.time() < end:
        first = next((r["w"] for r in site.rows("b") if r["cam"] == "cam1" and r["e"] not in old), None)
        time.sleep(0.2)
    assert first is not None, site.log("cam1")
    t = site.wait_tracked([1], first, 15)
    time.sleep(2.0)
    new = [r for r in site.rows("b") if r["cam"] == "cam1" and r["e"] not in old]
    dropped = site.dropped() - dropped0
    print(f"edge restart: new epoch's first batch seq {new[0]['s']}; tracked "
          f"{'never' if t is None else f'{t - first:.2f} s'} after it arrived; fusion dropped "
          f"{dropped} of the {len(new)} new batches")
    assert new[0]["s"] == 0 and len({r["e"] for r in new}) == 1
    assert t is not None and t - first <= 2.0, "a restarted edge's batches are tracked within 2 s"
    assert dropped <= len(new) // 10, "the new epoch's batches are not duplicates"


def test_router_down_10_s(site: Deployment) -> None:
    # the fusion alone subscribes to the blobs, as on a site: with a second subscriber the
    # edges' backlog goes out to whichever of the two is back first
    site.collect_blobs = False
    all_up(site)
    time.sleep(2.0)
    missing0 = site.fusion_counters()
    site.stop("router", signal.SIGKILL)
    down = time.time()
    time.sleep(10.0)
    site.start("router")
    end = time.time() + 30
    back = None
    while back is None and time.time() < end:
        st = [r for r in site.rows("s") if r["svc"] == "router" and r["w"] > down]
        back = st[0]["since"] if st else None  # when the new router's session was open
        time.sleep(0.2)
    assert back is not None, site.log("router")
    t = site.wait_tracked([0, 1], back, 20)
    time.sleep(2.0)
    edges = {r["id"]: r for r in site.rows("s") if r["svc"] == "edge" and r["w"] > back}
    c = site.fusion_counters()
    lost = {cam: c.get(f"tracker.{cam}.missing", 0) - missing0.get(f"tracker.{cam}.missing", 0)
            for cam in ("cam0", "cam1")}
    held = [(k, v["conn"], v["counters"].get("backlog_sent")) for k, v in edges.items()]
    print(f"router down 10 s: tracked {'never' if t is None else f'{t - back:.2f} s'} after its "
          f"return; batches the fusion never got {lost}; edges (id, connection, batches sent "
          f"from the backlog) {held}; batches the fusion dropped {site.dropped()}")
    assert set(edges) == {"cam0", "cam1"} and all(e["conn"] == "connected" for e in edges.values())
    assert all(e["counters"].get("connection.disconnected") == 1 for e in edges.values())
    assert t is not None and t - back <= 1.0, "tracks again within 1 s of the router's return"
    let_go = {k: int(v["info"].get("backlog_dropped_old", 0)) + int(v["info"].get("backlog_dropped_full", 0))
              for k, v in edges.items()}
    assert let_go == {"cam0": 0, "cam1": 0}, "the edges held the outage's batches"
    assert all(v["counters"].get("backlog_sent", 0) > 0 for v in edges.values())
    # what is lost: the batches put between the router's death and the edge noticing it
    # (polled every CONNECTION_POLL_S = 0.1 s: at most a frame or two at 15 fps)
    assert all(n <= 2 for n in lost.values()), lost
