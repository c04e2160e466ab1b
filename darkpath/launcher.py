"""The local launcher behind `darkpath up`: a site's router and services as child processes.

Each child's output is prefixed with its name; a child that dies is restarted with exponential
backoff (logged); SIGINT/SIGTERM stops them all (SIGTERM, then SIGKILL after a grace period).
"""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from pathlib import Path

from darkpath.schemas.config import SiteConfig

BACKOFF_START_S = 0.5
BACKOFF_MAX_S = 30.0
HEALTHY_AFTER_S = 20.0
STOP_GRACE_S = 3.0

# service name -> the module whose presence means the service is built
SERVICE_MODULES = {
    "edge": "darkpath.edge.service",
    "fusion": "darkpath.fusion.service",
    "scorer": "darkpath.scorer.service",
    "bridge": "darkpath.bridge.service",
    "console": "darkpath.console.service",
}


def free_port() -> int:
    """A free TCP port on 127.0.0.1 (for development sites, demos and tests)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def built(service: str) -> bool:
    return importlib.util.find_spec(SERVICE_MODULES[service]) is not None


@dataclass
class ChildSpec:
    name: str
    argv: list[str]
    restart_on_success: bool = True  # False: a child that exits with 0 has finished its job


@dataclass
class Child:
    spec: ChildSpec
    proc: subprocess.Popen[str] | None = None
    started_at: float = 0.0
    restarts: int = 0
    backoff_s: float = BACKOFF_START_S
    restart_at: float | None = None
    readers: list[threading.Thread] = field(default_factory=list)


def site_children(site: SiteConfig, site_path: Path, router: bool = True,
                  edges_exit_at_end: bool = False) -> tuple[list[ChildSpec], list[str]]:
    """The children a site needs, and the services not built yet (reported, not started)."""
    py = [sys.executable, "-m", "darkpath"]
    sp = str(site_path)
    specs: list[ChildSpec] = []
    missing: list[str] = []
    if router:
        specs.append(ChildSpec("router", [*py, "router", "--site", sp, "--id", "main"]))
    wanted: list[tuple[str, list[str]]] = [
        (f"edge:{cam}", ["edge", "--site", sp, "--camera", cam, "--id", cam]) for cam in site.cameras
    ]
    wanted += [("fusion", ["fusion", "--site", sp, "--id", "main"]),
               ("scorer", ["scorer", "--site", sp, "--id", "main"])]
    if site.robot.enabled:
        wanted.append(("bridge", ["bridge", "--site", sp, "--id", "main"]))
    if site.console.users:  # the web console serves once a login exists
        wanted.append(("console", ["console", "--site", sp, "--id", "main"]))
    for name, args in wanted:
        service = name.split(":")[0]
        if not built(service):
            missing.append(name)
        elif service == "edge" and edges_exit_at_end:
            specs.append(ChildSpec(name, [*py, *args, "--exit-at-end"], restart_on_success=False))
        else:
            specs.append(ChildSpec(name, [*py, *args]))
    return specs, missing


class Launcher:
    """Runs children, restarts those that fail (with backoff), stops them all on a signal.

    ``held`` children start only once ``ready()`` is true (checked about twice a second), or
    after ``hold_max_s`` anyway: cameras wait for the services that listen to them."""

    def __init__(self, specs: list[ChildSpec], out=None,
                 held: Collection[str] = (), ready: Callable[[], bool] | None = None,
                 hold_max_s: float = 120.0) -> None:
        self.children = [Child(s) for s in specs]
        self.out = out or sys.stdout
        self._lock = threading.Lock()
        self._stop = threading.Event()
        held_names = set(held)
        self._held = [c for c in self.children if c.spec.name in held_names] if ready else []
        self._ready = ready
        self._hold_max_s = hold_max_s

    def say(self, name: str, line: str) -> None:
        with self._lock:
            print(f"[{name}] {line}", file=self.out, flush=True)

    def _reader(self, child: Child, stream) -> None:
        for line in iter(stream.readline, ""):
            self.say(child.spec.name, line.rstrip())
        stream.close()

    def _start(self, child: Child) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        child.proc = subprocess.Popen(
            child.spec.argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=env, start_new_session=True,
        )
        child.started_at = time.monotonic()
        child.restart_at = None
        t = threading.Thread(target=self._reader, args=(child, child.proc.stdout), daemon=True)
        t.start()
        child.readers = [t]
        self.say("up", f"started {child.spec.name} (pid {child.proc.pid})")

    def poll(self) -> None:
        now = time.monotonic()
        for child in self.children:
            if child.proc is None:
                continue
            code = child.proc.poll()
            if code is None:
                if now - child.started_at > HEALTHY_AFTER_S:
                    child.backoff_s = BACKOFF_START_S
                continue
            if code == 0 and not child.spec.restart_on_success:
                if child.restart_at is None:
                    child.restart_at = float("inf")
                    self.say("up", f"{child.spec.name} finished")
                continue
            if child.restart_at is None:
                child.restart_at = now + child.backoff_s
                self.say("up", f"{child.spec.name} exited with code {code}; "
                               f"restarting in {child.backoff_s:.1f} s")
                child.backoff_s = min(child.backoff_s * 2, BACKOFF_MAX_S)
            elif now >= child.restart_at:
                child.restarts += 1
                self._start(child)

    def stop(self) -> None:
        self._stop.set()

    def finished(self, prefix: str) -> bool:
        """True when every child whose name starts with ``prefix`` has exited with 0."""
        kids = [c for c in self.children if c.spec.name.startswith(prefix)]
        return bool(kids) and all(c.proc is not None and c.proc.poll() == 0 for c in kids)

    def run(self, duration_s: float | None = None) -> int:
        previous = {}
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                previous[s] = signal.signal(s, lambda *_: self.stop())
        try:
            held_ids = {id(c) for c in self._held}
            for i, child in enumerate(c for c in self.children if id(c) not in held_ids):
                self._start(child)
                if i == 0 and child.spec.name == "router":
                    time.sleep(0.3)
            t0 = time.monotonic()
            end = None if duration_s is None else t0 + duration_s
            next_check = t0
            if self._held:
                self.say("up", f"{', '.join(c.spec.name for c in self._held)} wait for the "
                               "services they feed (a first start compiles kernels, ~20 s)")
            while not self._stop.is_set() and (end is None or time.monotonic() < end):
                self.poll()
                if self._held and time.monotonic() >= next_check:
                    self._release_held(time.monotonic() - t0)
                    next_check = time.monotonic() + 0.5
                self._stop.wait(0.1)
        finally:
            self.shutdown()
            for s, h in previous.items():
                signal.signal(s, h)
        return 0

    def _release_held(self, waited_s: float) -> None:
        assert self._ready is not None
        ready = self._ready()
        if not ready and waited_s < self._hold_max_s:
            return
        if ready:
            self.say("up", f"services live after {waited_s:.0f} s: starting the held children")
        else:
            self.say("up", f"services not live after {waited_s:.0f} s: starting the held "
                           "children anyway")
        held, self._held = self._held, []
        for child in held:
            self._start(child)

    def shutdown(self) -> None:
        live = [c for c in self.children if c.proc is not None and c.proc.poll() is None]
        for c in reversed(live):
            assert c.proc is not None
            c.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        for c in live:
            assert c.proc is not None
            try:
                c.proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.say("up", f"{c.spec.name} did not stop in {STOP_GRACE_S:.0f} s; killing")
                c.proc.kill()
                c.proc.wait()
        for c in self.children:
            for t in c.readers:
                t.join(timeout=1.0)
        self.say("up", "all stopped")
