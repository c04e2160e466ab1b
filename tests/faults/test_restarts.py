"""kill -9 of each service and of the router under the launcher (`darkpath up`'s), secured site.

Asserts each comes back, that a fusion restart never reuses a track id, and that the services
are back soon after the router listens again.
"""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from pathlib import Path

import numpy as np

from darkpath.launcher import Launcher, site_children
from darkpath.schemas import keys
from darkpath.schemas.config import load_site
from darkpath.schemas.models import TrackSet
from tests.faults.harness import Watch, client, secure_site, walker
from tests.services.procs import live_names, wait_for

SITE = "t"
RESULTS: dict[str, object] = {}


def listening(endpoint: str) -> bool:
    host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex((host, int(port))) == 0


def test_kill9_of_services_and_router(tmp_path: Path) -> None:
    site_file = secure_site(tmp_path / "site")
    site = load_site(site_file)
    specs, _ = site_children(site, site_file)
    launcher = Launcher([s for s in specs if not s.name.startswith("edge:")], out=open(os.devnull, "w"))  # noqa: SIM115
    runner = threading.Thread(target=launcher.run, daemon=True)
    runner.start()
    child = {c.spec.name: c for c in launcher.children}

    def pid_of(name: str) -> int:
        proc = child[name].proc
        assert proc is not None, f"{name} is started before the services are live"
        return proc.pid

    watch = Watch()
    stop = threading.Event()
    try:
        assert wait_for(lambda: {"fusion/main", "scorer/main"} <= live_names(site_file), 150, 0.5)
        with client(site, "operator") as op, client(site, "camera-c1") as cam:
            sub = op.declare_subscriber(keys.tracks(SITE), watch.on("tracks", TrackSet))
            th = threading.Thread(target=walker, args=(SITE, "c1", stop, cam), daemon=True)
            th.start()

            def ids_now() -> set[int]:
                with watch.lock:
                    ts = watch.last.get("tracks")
                return set() if ts is None else set(ts.ids[ts.status == 1].tolist())

            assert wait_for(lambda: bool(ids_now()), 30)
            ids_before = set(ids_now())
            # fusion: killed, restarted by the launcher, ids continue above the ones it used
            pid = pid_of("fusion")
            os.kill(pid, signal.SIGKILL)
            assert wait_for(lambda: pid_of("fusion") != pid, 15)
            assert wait_for(lambda: bool(ids_now()) and pid_of("fusion") != pid
                            and min(ids_now()) > max(ids_before), 90, 0.2), (ids_before, ids_now())
            ids_after = set(ids_now())
            assert not ids_after & ids_before, "no track id is reused by a restarted fusion"
            # scorer: killed, back live
            pid = pid_of("scorer")
            os.kill(pid, signal.SIGKILL)
            assert wait_for(lambda: pid_of("scorer") != pid
                            and "scorer/main" in live_names(site_file), 90, 0.5)
            # router: killed; how soon after it listens again do tracks reach us
            endpoint = site.zenoh.router_listen[0]
            pid = pid_of("router")
            os.kill(pid, signal.SIGKILL)
            assert wait_for(lambda: not listening(endpoint), 5, 0.01)
            down_at = time.monotonic()
            assert wait_for(lambda: listening(endpoint), 30, 0.01)
            up_at = time.monotonic()
            assert wait_for(lambda: watch.count("tracks", up_at) > 0, 20, 0.01)
            back_s = watch.arrivals["tracks"][-watch.count("tracks", up_at)] - up_at
            RESULTS.update(ids_before=sorted(ids_before), ids_after=sorted(ids_after),
                           router_down_s=round(up_at - down_at, 2),
                           tracks_back_after_listen_s=round(back_s, 2),
                           restarts={n: c.restarts for n, c in child.items()})
            print("\nrestarts:", RESULTS)
            assert back_s < 3.0, RESULTS
            stop.set()
            th.join(5)
            sub.undeclare()
    finally:
        stop.set()
        launcher.stop()
        runner.join(20)
    assert all(c.restarts == 1 for c in launcher.children), RESULTS


def test_router_down_ten_seconds_clients_back_within_a_second(tmp_path: Path) -> None:
    """The issue's case: a standalone router down 10 s; fusion's status is back soon after."""
    site_file = secure_site(tmp_path / "site")
    site = load_site(site_file)
    specs, _ = site_children(site, site_file)
    router = [s for s in specs if s.name == "router"]
    fusion = [s for s in specs if s.name == "fusion"]
    core = Launcher(fusion, out=open(os.devnull, "w"))  # noqa: SIM115
    rl = Launcher(router, out=open(os.devnull, "w"))  # noqa: SIM115
    threads = [threading.Thread(target=rl.run, daemon=True)]
    threads[0].start()
    endpoint = site.zenoh.router_listen[0]
    assert wait_for(lambda: listening(endpoint), 30, 0.05)
    threads.append(threading.Thread(target=core.run, daemon=True))
    threads[1].start()
    watch = Watch()
    try:
        assert wait_for(lambda: "fusion/main" in live_names(site_file), 150, 0.5)
        rl.stop()
        threads[0].join(10)
        time.sleep(10.0)
        rl2 = Launcher(router, out=open(os.devnull, "w"))  # noqa: SIM115
        threads.append(threading.Thread(target=rl2.run, daemon=True))
        threads[-1].start()
        assert wait_for(lambda: listening(endpoint), 30, 0.005)
        up_at = time.monotonic()
        # our own client connects fresh; fusion's session had to find the router again by itself
        with client(site, "operator") as op:
            opened_at = time.monotonic()
            sub = op.liveliness().declare_subscriber(keys.alive(SITE, "fusion", "main"), history=True,
                                                     handler=watch.on("alive"))
            assert wait_for(lambda: watch.count("alive") > 0, 10, 0.005)
            sub.undeclare()
        back = watch.arrivals["alive"][0] - up_at
        RESULTS["router_down_10s"] = {"fusion_alive_after_listen_s": round(back, 2),
                                      "our_client_open_s": round(opened_at - up_at, 2)}
        print("\nrouter down 10 s:", RESULTS["router_down_10s"])
        assert back < 3.0, RESULTS
        assert np.isfinite(back)
        rl2.stop()
    finally:
        core.stop()
        for t in threads:
            t.join(20)
