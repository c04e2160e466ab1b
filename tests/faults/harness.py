"""A secured site over loopback for the fault suite, and what a test watches on it."""

from __future__ import annotations

import contextlib
import itertools
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml
import zenoh

from darkpath.bus.session import open_session
from darkpath.commands.secure import init_site
from darkpath.schemas import keys
from darkpath.schemas.codec import DecodeError, decode
from darkpath.schemas.config import SiteConfig, load_site
from darkpath.schemas.models import BlobBatch, Message
from tests.conftest import free_port, write_minimal_site

IDENTITY_H = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def secure_site(folder: Path, cameras: tuple[str, ...] = ("c0", "c1"), robot: bool = False) -> Path:
    """A minimal site (5 x 4 m map) with cameras, credentials made by `secure init`."""
    cams = {c: {"source": f"{c}.mp4", "homography": IDENTITY_H} for c in cameras}
    path = write_minimal_site(folder, free_port(), cameras=cams)
    for c in cameras:
        (folder / f"{c}.mp4").write_bytes(b"")
    if robot:
        data = yaml.safe_load(path.read_text())
        data["robot"] = {"enabled": True, "rate_limit_hz": 20.0}
        path.write_text(yaml.safe_dump(data, sort_keys=False))
    init_site(load_site(path, check_files=False), [])
    return path


def client(site: SiteConfig, identity: str, timeout_ms: int = 5000) -> zenoh.Session:
    cfg = site.zenoh.model_copy()
    cfg.connect_timeout_ms = timeout_ms
    return open_session(cfg, identity=identity)


def blob_batch(site: str, cam: str, seq: int, t: float, xy: np.ndarray) -> BlobBatch:
    n = len(xy)
    return BlobBatch(site=site, camera=cam, seq=seq, t=t, image_size=(640, 480), ground_xy=xy,
                     bbox=np.zeros((n, 4)), foot_px=np.zeros((n, 2)), area_px=np.full(n, 500.0),
                     area_m2=np.full(n, 0.3), marker=np.zeros(n))


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for {pid}")


class Watch:
    """Arrival times and last messages on keys, decoded as ``kind``s (from a Zenoh thread)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.arrivals: dict[str, list[float]] = defaultdict(list)
        self.last: dict[str, Any] = {}
        self.raw: dict[str, list[bytes]] = defaultdict(list)

    def on(self, name: str, expect: type[Message] | None = None,
           keep_raw: bool = False) -> Callable[[zenoh.Sample], None]:
        def callback(sample: zenoh.Sample) -> None:
            data = sample.payload.to_bytes()
            msg: Message | None = None
            if expect is not None:
                try:
                    msg = decode(data, expect)
                except DecodeError:
                    return
            with self.lock:
                self.arrivals[name].append(time.monotonic())
                self.last[name] = msg
                if keep_raw:
                    self.raw[name].append(data)
        return callback

    def max_gap(self, name: str, since: float, until: float) -> float:
        """Longest silence on ``name`` within [since, until] (the edges count)."""
        with self.lock:
            ts = [t for t in self.arrivals[name] if since <= t <= until]
        edges = [since, *ts, until]
        return max(b - a for a, b in itertools.pairwise(edges))

    def count(self, name: str, since: float = 0.0) -> int:
        with self.lock:
            return sum(t >= since for t in self.arrivals[name])


def walker(site: str, cam: str, stop: threading.Event, session: zenoh.Session, fps: float = 10.0) -> int:
    """One person walking back and forth across the map, seen by ``cam`` in real time."""
    pub = session.declare_publisher(keys.blobs(site, cam))
    from darkpath.schemas.codec import encode

    k = 0
    t0 = time.time()
    rng = np.random.default_rng(7)
    while not stop.is_set():  # the session may close under it at the end of a test
        t = time.time()
        phase = ((t - t0) * 0.3) % 4.0
        x = 0.5 + (phase if phase < 2.0 else 4.0 - phase)
        xy = np.array([[x, 2.0]]) + rng.normal(0, 0.05, (1, 2))
        try:
            pub.put(encode(blob_batch(site, cam, k, t, xy)))
        except zenoh.ZError:
            break
        k += 1
        stop.wait(max(0.0, t0 + k / fps - time.time()))
    with contextlib.suppress(zenoh.ZError):
        pub.undeclare()
    return k
