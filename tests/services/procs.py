"""Running darkpath services as real processes for the service tests."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import zenoh

from darkpath.commands.status import live_services
from darkpath.schemas.config import load_site
from tests.conftest import ROOT


def wait_for(pred: Callable[[], bool], timeout: float, step: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return pred()


def live_names(site_file: Path) -> set[str]:
    try:
        return {f"{r['service']}/{r['id']}" for r in live_services(load_site(site_file), 0.1)}
    except zenoh.ZError:
        return set()


class Proc:
    """A child process whose merged output is collected by a thread."""

    def __init__(self, args: list[str]) -> None:
        self.p = subprocess.Popen([sys.executable, "-m", *args], cwd=ROOT, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        stdout = self.p.stdout
        assert stdout is not None
        self.t = threading.Thread(target=lambda: self.lines.extend(iter(stdout.readline, "")),
                                  daemon=True)
        self.t.start()

    def stop(self, timeout: float = 5.0) -> int:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
        self.t.join(2)
        return int(self.p.returncode)

    @property
    def output(self) -> str:
        return "".join(self.lines)


@contextmanager
def services(
    site_file: Path, *specs: tuple[str, list[str]], timeout: float = 30.0
) -> Iterator[dict[str, Proc]]:
    """Start ``darkpath router`` then each (service/id, argv) and wait until all are live."""
    procs = {"router/main": Proc(["darkpath", "router", "--site", str(site_file), "--id", "main"])}
    try:
        assert wait_for(lambda: "router/main" in live_names(site_file), timeout), procs["router/main"].output
        for name, argv in specs:
            procs[name] = Proc(["darkpath", *argv])
        want = set(procs)
        ok = wait_for(lambda: want <= live_names(site_file), timeout, 0.2)
        assert ok, {n: p.output[-2000:] for n, p in procs.items()}
        yield procs
    finally:
        for p in reversed(list(procs.values())):
            p.stop()
