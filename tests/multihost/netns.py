"""Hosts as Linux network namespaces: a core and camera hosts on one private bridge.

The core holds the bridge (10.R.0.1/24); camera host ``cam<i>`` is 10.R.0.<10+i> behind a veth
pair whose core end can be set down to cut that host's link. Needs root and ``ip``.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


def unavailable() -> str | None:
    """Why namespaces cannot be made here, or None."""
    if shutil.which("ip") is None:
        return "the `ip` tool (iproute2) is not installed"
    if os.geteuid() != 0:
        return "creating network namespaces needs root"
    probe = f"dpprobe{os.getpid()}"
    made = _ip("netns", "add", probe)
    if made.returncode != 0:
        return f"`ip netns add` failed: {made.stderr.strip()}"
    _ip("netns", "del", probe)
    return None


class Hosts:
    """``core`` and ``cams`` namespaces, made by :meth:`up` and removed by :meth:`down`."""

    def __init__(self, n_cams: int) -> None:
        tag = os.getpid() % 10_000
        self.tag = tag
        self.subnet = 10 + tag % 200
        self.core = f"dp{tag}core"
        self.cams = [f"dp{tag}cam{i}" for i in range(n_cams)]
        self.core_ip = f"10.{self.subnet}.0.1"

    def _veth(self, i: int) -> tuple[str, str]:
        return f"dp{self.tag}c{i}", f"dp{self.tag}e{i}"  # (core end, camera end)

    def cam_ip(self, i: int) -> str:
        return f"10.{self.subnet}.0.{10 + i}"

    def _run(self, *args: str) -> None:
        done = _ip(*args)
        if done.returncode != 0:
            raise RuntimeError(f"ip {' '.join(args)}: {done.stderr.strip()}")

    def up(self) -> Hosts:
        for ns in (self.core, *self.cams):
            self._run("netns", "add", ns)
            self._run("-n", ns, "link", "set", "lo", "up")
        self._run("-n", self.core, "link", "add", "br0", "type", "bridge")
        self._run("-n", self.core, "addr", "add", f"{self.core_ip}/24", "dev", "br0")
        self._run("-n", self.core, "link", "set", "br0", "up")
        for i, ns in enumerate(self.cams):
            core_end, cam_end = self._veth(i)
            self._run("link", "add", core_end, "netns", self.core, "type", "veth",
                      "peer", "name", cam_end, "netns", ns)
            self._run("-n", self.core, "link", "set", core_end, "master", "br0", "up")
            self._run("-n", ns, "addr", "add", f"{self.cam_ip(i)}/24", "dev", cam_end)
            self._run("-n", ns, "link", "set", cam_end, "up")
        return self

    def down(self) -> None:
        for ns in (self.core, *self.cams):
            _ip("netns", "del", ns)

    def cut(self, i: int, cut: bool = True) -> None:
        """Cut (or restore) camera host ``i``'s link at the core's end."""
        self._run("-n", self.core, "link", "set", self._veth(i)[0], "down" if cut else "up")

    def popen(self, ns: str, argv: list[str], log: Path) -> subprocess.Popen[bytes]:
        """``argv`` run inside namespace ``ns``, its output to ``log``."""
        with open(log, "ab") as out:
            return subprocess.Popen(["ip", "netns", "exec", ns, *argv], stdout=out,
                                    stderr=subprocess.STDOUT, cwd=Path(__file__).resolve().parents[2])


def stop(procs: list[subprocess.Popen[bytes]]) -> None:
    """SIGTERM each process still running, last started first; kill what is not gone in 6 s."""
    for p in reversed(procs):
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(6)
            except subprocess.TimeoutExpired:
                p.kill()
