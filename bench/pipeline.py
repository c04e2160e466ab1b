"""Benchmark: the fusion service over Zenoh: frame-to-tracks latency and camera capacity.

    .venv/bin/python bench/pipeline.py [--quick] [--write] [--profile N] [--steps 8,16,32]
                                       [--fusion-script SCRIPT]

In one run, on 127.0.0.1 with multicast scouting off:
1. starts ``darkpath router`` and the real ``darkpath fusion`` as separate processes
   (its cycle is event-driven: a frame is processed once every expected camera delivered);
2. anchor: the raw Zenoh round trip through the same router: this process puts an encoded
   8-blob BlobBatch, an echo process republishes it, the arrival back here is timed;
3. latency: 2 simulated cameras (this process, one client session shared by all cameras,
   one publisher per camera) put BlobBatch messages at 15 fps, 8 blobs each (8 walkers on
   smooth paths in a 20 m square, sigma 0.1 m noise per camera); a frame's latency is the
   arrival of the first TrackSet with TrackSet.t >= the frame's capture time minus that time
   (capture time = time.time() at the put; same host, same clock). Run at the shipped
   fusion.feeder.max_wait_s and (full runs) at 0.01 s;
4. capacity: 1, 2, 4, ... cameras (every camera sees the same 8 walkers, with its own noise;
   cameras are evenly staggered in phase), fusion restarted per step; over each window the
   track-set lag (arrival minus TrackSet.t), its slope, fusion's status counters, and the CPU
   of fusion, the router and this publisher process;
5. prints the tables; full runs (or --write) replace their section in bench/RESULTS.md.

``--profile N`` also runs fusion under cProfile at N cameras and prints where the time goes.
Every child is stopped on exit, Ctrl-C or error (and gets SIGTERM if this process dies).
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import os
import pstats
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import yaml
import zenoh

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from darkpath.fusion.params import FeederParams  # noqa: E402
from darkpath.schemas import keys  # noqa: E402
from darkpath.schemas.arrays import array_to_wire  # noqa: E402
from darkpath.schemas.codec import decode, encode  # noqa: E402
from darkpath.schemas.models import SCHEMA_VERSION, BlobBatch, ServiceStatus, TrackSet  # noqa: E402
from tests.conftest import free_port, write_minimal_site  # noqa: E402
from tests.services.procs import wait_for  # noqa: E402

SITE = "bench"
FPS = 15.0
BLOBS = 8
SIGMA_M = 0.1
SQUARE_M = 20.0
MSGPACK = zenoh.Encoding("application/msgpack")
PING_KEY = f"{keys.site_root(SITE)}/bench/ping"
PONG_KEY = f"{keys.site_root(SITE)}/bench/pong"
RESULTS = ROOT / "bench" / "RESULTS.md"
BEGIN = "<!-- bench/pipeline.py: begin -->"
END = "<!-- bench/pipeline.py: end -->"
FULL_STEPS = (1, 2, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128)
QUICK_STEPS = (2, 8, 32)
SLOPE_LIMIT = 0.01  # s of lag per s: above this the lag grows
THROUGHPUT_LIMIT = 0.97  # processed / published
_CLK_TCK = os.sysconf("SC_CLK_TCK")


# ---- the scene ------------------------------------------------------------------------------


class Walkers:
    """``n`` people on smooth Lissajous paths inside a ``side`` metre square, about 1 m/s."""

    def __init__(self, n: int = BLOBS, side: float = SQUARE_M, seed: int = 7) -> None:
        rng = np.random.default_rng(seed)
        half = side / 2.0
        self.centre = np.full((n, 2), half)
        self.amp = rng.uniform(0.35 * half, 0.85 * half, (n, 2))
        self.omega = (0.75 / self.amp) * rng.uniform(0.8, 1.2, (n, 2))  # peak 0.6-0.9 m/s/axis
        self.phase = rng.uniform(0.0, 2.0 * np.pi, (n, 2))
        self.t0 = time.time()

    def at(self, t: float) -> np.ndarray:
        """(n, 2) true positions at wall time ``t``."""
        return self.centre + self.amp * np.sin(self.omega * (t - self.t0) + self.phase)


class CameraEncoder:
    """The exact wire bytes of a BlobBatch (same as schemas.codec.encode), without pydantic:
    the constant columns are built once, only seq, t and ground_xy change per frame."""

    def __init__(self, camera: str) -> None:
        foot = np.column_stack([np.linspace(60.0, 580.0, BLOBS), np.full(BLOBS, 400.0)])
        bbox = np.column_stack([foot[:, 0] - 15, foot[:, 1] - 80, foot[:, 0] + 15, foot[:, 1]])
        self.data: dict[str, Any] = {
            "site": SITE, "camera": camera, "epoch": 0, "seq": 0, "t": 0.0, "image_size": (640, 480),
            "ground_xy": None, "bbox": array_to_wire(bbox), "foot_px": array_to_wire(foot),
            "area_px": array_to_wire(np.full(BLOBS, 2400.0)),
            "area_m2": array_to_wire(np.full(BLOBS, 0.5)),
            "marker": array_to_wire(np.zeros(BLOBS)), "foot_hidden": None, "state": "running",
        }
        self.envelope = {"v": SCHEMA_VERSION, "kind": BlobBatch.kind, "data": self.data}
        self._xy = {"dtype": "<f8", "shape": [BLOBS, 2], "data": b""}
        self.data["ground_xy"] = self._xy
        self._pack = msgpack.Packer(use_bin_type=True).pack

    def encode(self, seq: int, t: float, xy: np.ndarray) -> bytes:
        self.data["seq"] = seq
        self.data["t"] = t
        self._xy["data"] = np.ascontiguousarray(xy, dtype="<f8").tobytes()
        return self._pack(self.envelope)


def check_encoder() -> bytes:
    """The fast encoder must produce codec.encode's bytes, and they must decode."""
    enc = CameraEncoder("cam00")
    xy = Walkers().at(time.time())
    fast = enc.encode(3, 12.5, xy)
    ref = BlobBatch(
        site=SITE, camera="cam00", seq=3, t=12.5, image_size=(640, 480), ground_xy=xy,
        bbox=np.frombuffer(enc.data["bbox"]["data"]).reshape(BLOBS, 4),
        foot_px=np.frombuffer(enc.data["foot_px"]["data"]).reshape(BLOBS, 2),
        area_px=np.full(BLOBS, 2400.0), area_m2=np.full(BLOBS, 0.5), marker=np.zeros(BLOBS),
    )
    if encode(ref) != fast:
        raise SystemExit("bench encoder bytes differ from schemas.codec.encode")
    back = decode(fast, BlobBatch)
    assert np.array_equal(back.ground_xy, xy) and back.seq == 3
    return fast


# ---- processes --------------------------------------------------------------------------------


def _die_with_parent() -> None:
    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


class Children:
    """Child processes with their output in log files; stop() is idempotent."""

    def __init__(self, logdir: Path) -> None:
        self.logdir = logdir
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def start(self, name: str, argv: list[str]) -> subprocess.Popen[bytes]:
        self.stop(name)
        log = open(self.logdir / f"{name}.log", "ab")  # noqa: SIM115 (kept by the child)
        p = subprocess.Popen([sys.executable, *argv], cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, preexec_fn=_die_with_parent)
        log.close()
        self.procs[name] = p
        return p

    def stop(self, name: str, timeout: float = 5.0) -> None:
        p = self.procs.pop(name, None)
        if p is None or p.poll() is not None:
            return
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()

    def stop_all(self) -> None:
        for name in reversed(list(self.procs)):
            self.stop(name)

    def tail(self, name: str, n: int = 2000) -> str:
        path = self.logdir / f"{name}.log"
        return path.read_text(errors="replace")[-n:] if path.exists() else ""


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process (all its threads), seconds."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK


def client_config(endpoint: str) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("connect/endpoints", f'["{endpoint}"]')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("connect/timeout_ms", "10000")
    return c


def wait_port(port: int, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        with socket.socket() as s:
            s.settimeout(0.2)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return True
        time.sleep(0.1)
    return False


def echo_main(endpoint: str) -> int:
    """The anchor's echo: republish every ping on the pong key until a b"stop"."""
    with zenoh.open(client_config(endpoint)) as session:
        sub = session.declare_subscriber(PING_KEY)
        pub = session.declare_publisher(PONG_KEY, encoding=MSGPACK)
        while True:
            sample = sub.recv()
            data = sample.payload.to_bytes()
            if data == b"stop":
                break
            pub.put(data)
    return 0


# ---- observing fusion -------------------------------------------------------------------------


class Observer:
    """Track sets and fusion status, recorded with their wall-clock arrival time; the callbacks
    only append (decoding happens after each window, off the measurement)."""

    def __init__(self, session: zenoh.Session) -> None:
        self.tracks: list[tuple[float, bytes]] = []
        self.status: list[tuple[float, bytes]] = []
        self._subs = [
            session.declare_subscriber(keys.tracks(SITE), self._on_tracks),
            session.declare_subscriber(keys.status(SITE, "fusion", "main"), self._on_status),
        ]

    def _on_tracks(self, sample: zenoh.Sample) -> None:
        self.tracks.append((time.time(), sample.payload.to_bytes()))

    def _on_status(self, sample: zenoh.Sample) -> None:
        self.status.append((time.time(), sample.payload.to_bytes()))

    def clear(self) -> None:
        self.tracks = []
        self.status = []

    def close(self) -> None:
        for s in self._subs:
            with contextlib.suppress(Exception):
                s.undeclare()


# ---- the run ----------------------------------------------------------------------------------


@dataclass
class Published:
    t: np.ndarray  # (n,) capture time = put time
    camera: np.ndarray  # (n,) camera index
    late: np.ndarray  # (n,) put time minus its schedule, s
    put_s: np.ndarray  # (n,) seconds inside put()
    wall_s: float
    thread_cpu_s: float
    process_cpu_s: float


def publish(
    pubs: list[zenoh.Publisher], encoders: list[CameraEncoder], walkers: Walkers,
    duration: float, rng: np.random.Generator, seq0: int = 0,
) -> Published:
    """Every camera at FPS, evenly staggered, for ``duration`` seconds (schedule-driven)."""
    n = len(pubs)
    period = 1.0 / FPS
    total = int(duration * FPS) * n
    noise = rng.normal(0.0, SIGMA_M, (total, BLOBS, 2))
    t_arr, late, put_s = np.zeros(total), np.zeros(total), np.zeros(total)
    cams = np.tile(np.arange(n), total // n)
    cpu0, pcpu0 = time.thread_time(), time.process_time()
    start = time.time() + 0.02
    hard_end = start + duration + 5.0
    done = 0
    for i in range(total):
        f, k = divmod(i, n)
        due = start + (f + k / n) * period
        delay = due - time.time()
        if delay > 0:
            time.sleep(delay)
        t = time.time()
        if t > hard_end:  # put() blocked by back-pressure; give up on the rest
            break
        payload = encoders[k].encode(seq0 + f, t, walkers.at(t) + noise[i])
        pubs[k].put(payload)
        t_arr[i], late[i], put_s[i] = t, t - due, time.time() - t
        done = i + 1
    wall = time.time() - start
    return Published(t_arr[:done], cams[:done], late[:done], put_s[:done], wall,
                     time.thread_time() - cpu0, time.process_time() - pcpu0)


@dataclass
class Window:
    cams: int
    reorder_s: float | None
    pub: Published
    arrival: np.ndarray  # (m,) track-set arrival wall times
    ts_t: np.ndarray  # (m,) TrackSet.t
    confirmed: np.ndarray  # (m,) confirmed tracks per set
    err_m: np.ndarray  # (m,) median distance of confirmed tracks to the nearest walker
    status0: ServiceStatus | None
    status1: ServiceStatus | None
    statuses: list[ServiceStatus]
    fusion_cpu: float
    router_cpu: float
    t_begin: float
    t_end: float
    extra: dict[str, Any] = field(default_factory=dict)

    # -- derived --
    def measured(self) -> np.ndarray:
        return (self.pub.t >= self.t_begin) & (self.pub.t <= self.t_end)

    def latency(self) -> tuple[np.ndarray, int]:
        """Per measured frame: first track set with t >= frame t, arrival minus put time."""
        sel = self.measured()
        ft = self.pub.t[sel]
        if self.arrival.size == 0:
            return np.zeros(0), int(ft.size)
        order = np.argsort(self.arrival, kind="stable")
        arr, tt = self.arrival[order], np.maximum.accumulate(self.ts_t[order])
        idx = np.searchsorted(tt, ft, side="left")
        ok = idx < arr.size
        return arr[idx[ok]] - ft[ok], int(np.count_nonzero(~ok))

    def lag(self) -> tuple[np.ndarray, np.ndarray]:
        in_win = (self.arrival >= self.t_begin) & (self.arrival <= self.t_end) & (self.ts_t > 0)
        return self.arrival[in_win], self.arrival[in_win] - self.ts_t[in_win]

    def slope(self) -> float:
        a, lag = self.lag()
        if a.size < 5:
            return float("nan")
        return float(np.polyfit(a - a[0], lag, 1)[0])

    def counter_delta(self, name: str) -> int:
        if self.status0 is None or self.status1 is None:
            return -1
        return int(self.status1.counters.get(name, 0) - self.status0.counters.get(name, 0))

    def processed_rate(self) -> float:
        return self.processed_ratio() * self.put_rate()

    def processed_ratio(self) -> float:
        """Batches fusion processed between two status messages over the batches put in the
        same interval shifted back by the median lag (what those cycles could have seen)."""
        if self.status0 is None or self.status1 is None:
            return float("nan")
        _, lag = self.lag()
        shift = float(np.median(lag)) if lag.size else 0.0
        lo, hi = self.status0.t - shift, self.status1.t - shift
        n_put = int(np.count_nonzero((self.pub.t > lo) & (self.pub.t <= hi)))
        return self.counter_delta("tracker.batches_processed") / max(n_put, 1)

    def put_rate(self) -> float:
        sel = self.measured()
        return float(np.count_nonzero(sel)) / max(self.t_end - self.t_begin, 1e-9)

    def drops(self) -> int:
        return sum(max(self.counter_delta(c), 0) for c in
                   ("bridge_dropped", "tracker.batches_late", "tracker.batches_overflow",
                    "invalid"))

    def keeps_up(self) -> bool:
        s = self.slope()
        ratio = self.processed_ratio()
        return bool(np.isfinite(s) and s < SLOPE_LIMIT and ratio >= THROUGHPUT_LIMIT
                    and self.drops() == 0)

    def cycle_ms(self) -> tuple[float, float]:
        v = [float(s.info.get("cycle_ms") or 0.0) for s in self.statuses]
        return (float(np.median(v)), float(np.max(v))) if v else (float("nan"), float("nan"))


class Bench:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.tmp = Path(tempfile.mkdtemp(prefix="darkpath-bench-"))
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.children = Children(self.tmp)
        self.sites: dict[float | None, Path] = {}
        self.rng = np.random.default_rng(11)
        self.walkers = Walkers()
        self.session: zenoh.Session | None = None
        self.cam_session: zenoh.Session | None = None
        self.observer: Observer | None = None
        self.t_start = time.monotonic()

    def site_file(self, max_wait_s: float | None) -> Path:
        if max_wait_s not in self.sites:
            folder = self.tmp / f"site-{len(self.sites)}"
            path = write_minimal_site(folder, self.port, site=SITE)
            data = yaml.safe_load(path.read_text())
            if max_wait_s is not None:
                data["fusion"] = {"feeder": {"max_wait_s": float(max_wait_s)}}
            data["zenoh"]["multicast_scouting"] = False
            path.write_text(yaml.safe_dump(data, sort_keys=False))
            self.sites[max_wait_s] = path
        return self.sites[max_wait_s]

    # -- lifecycle --
    def start_router(self) -> None:
        site = self.site_file(None)
        self.children.start("router", ["-m", "darkpath", "router", "--site", str(site), "--id", "main"])
        if not wait_port(self.port, 30):
            raise RuntimeError(f"router did not listen:\n{self.children.tail('router')}")
        self.session = zenoh.open(client_config(self.endpoint))
        self.cam_session = zenoh.open(client_config(self.endpoint))
        self.observer = Observer(self.session)

    def start_fusion(self, reorder_s: float | None, profile: Path | None = None) -> int:
        assert self.observer is not None
        self.children.stop("fusion")
        site = self.site_file(reorder_s)
        head = [self.args.fusion_script] if self.args.fusion_script else ["-m", "darkpath"]
        argv = [*head, "fusion", "--site", str(site), "--id", "main"]
        if profile is not None:
            argv = ["-m", "cProfile", "-o", str(profile), *argv]
        self.observer.clear()
        t0 = time.time()
        p = self.children.start("fusion", argv)
        observer = self.observer
        ok = wait_for(lambda: any(a > t0 for a, _ in observer.status) or p.poll() is not None, 40)
        if not ok or p.poll() is not None:
            raise RuntimeError(f"fusion did not come up:\n{self.children.tail('fusion')}")
        return p.pid

    def close(self) -> None:
        if self.observer is not None:
            self.observer.close()
        for s in (self.cam_session, self.session):
            if s is not None:
                with contextlib.suppress(Exception):
                    s.close()
        self.children.stop_all()

    # -- anchor --
    def anchor(self, n: int) -> np.ndarray:
        assert self.session is not None
        self.children.start("echo", [str(Path(__file__).resolve()), "--echo", self.endpoint])
        arrived: list[float] = []
        ev = threading.Event()

        def on_pong(_: zenoh.Sample) -> None:
            arrived.append(time.perf_counter())
            ev.set()

        sub = self.session.declare_subscriber(PONG_KEY, on_pong)
        pub = self.session.declare_publisher(PING_KEY, encoding=MSGPACK)
        payload = check_encoder()
        try:
            up = False
            for _ in range(200):  # until the echo's subscription has propagated
                ev.clear()
                pub.put(payload)
                if ev.wait(0.05):
                    up = True
                    break
            if not up:
                raise RuntimeError(f"echo did not answer:\n{self.children.tail('echo')}")
            time.sleep(0.2)
            rtt = []
            for _ in range(n):
                ev.clear()
                arrived.clear()
                t0 = time.perf_counter()
                pub.put(payload)
                if ev.wait(1.0):
                    rtt.append(arrived[0] - t0)
                time.sleep(0.004)
            pub.put(b"stop")
        finally:
            sub.undeclare()
            pub.undeclare()
            time.sleep(0.1)
            self.children.stop("echo", 2.0)
        return np.array(rtt)

    # -- one window of n cameras --
    def window(self, n_cams: int, reorder_s: float | None, warmup: float, duration: float,
               profile: Path | None = None) -> Window:
        assert self.cam_session is not None and self.observer is not None
        fusion_pid = self.start_fusion(reorder_s, profile)
        router_pid = self.children.procs["router"].pid
        names = [f"cam{k:02d}" for k in range(n_cams)]
        pubs = [self.cam_session.declare_publisher(keys.blobs(SITE, c), encoding=MSGPACK,
                                                   congestion_control=zenoh.CongestionControl.BLOCK)
                for c in names]
        encoders = [CameraEncoder(c) for c in names]
        time.sleep(0.3)  # let the publishers' routes settle
        try:
            box: dict[str, Any] = {}

            def cpu_mark() -> None:
                box["f0"], box["r0"] = cpu_seconds(fusion_pid), cpu_seconds(router_pid)
                box["t0"] = time.time()

            t_begin = time.time() + 0.02 + warmup
            timer = threading.Timer(warmup + 0.02, cpu_mark)
            timer.start()
            pub = publish(pubs, encoders, self.walkers, warmup + duration, self.rng)
            timer.join()
            f1, r1, t1 = cpu_seconds(fusion_pid), cpu_seconds(router_pid), time.time()
            t_end = min(t1, t_begin + duration)
            time.sleep(0.6)  # the last frames' track sets
        finally:
            for p in pubs:
                with contextlib.suppress(Exception):
                    p.undeclare()
        tracks = list(self.observer.tracks)
        status = list(self.observer.status)
        if profile is not None:
            self.children.stop("fusion", 10.0)
        span = max(t1 - box["t0"], 1e-9)
        # scale the publisher's CPU to the measured part of the run
        frac = duration / max(warmup + duration, 1e-9)
        pub.thread_cpu_s *= frac
        pub.process_cpu_s *= frac
        w = self._analyse(n_cams, reorder_s, pub, tracks, status, t_begin, t_end,
                          (f1 - box["f0"]) / span, (r1 - box["r0"]) / span)
        return w

    def _analyse(self, n_cams: int, reorder_s: float | None, pub: Published,
                 tracks: list[tuple[float, bytes]], status: list[tuple[float, bytes]],
                 t_begin: float, t_end: float, fusion_cpu: float, router_cpu: float) -> Window:
        arrival, ts_t, conf, err = [], [], [], []
        for a, raw in tracks:
            ts = decode(raw, TrackSet)
            arrival.append(a)
            ts_t.append(ts.t)
            c = ts.status == 1
            conf.append(int(c.sum()))
            if c.any() and ts.t > 0:
                truth = self.walkers.at(ts.t)
                d = np.linalg.norm(ts.mean[c][:, None, :] - truth[None], axis=2).min(axis=1)
                err.append(float(np.median(d)))
            else:
                err.append(np.nan)
        sts = [(a, decode(raw, ServiceStatus)) for a, raw in status]
        in_win = [s for a, s in sts if t_begin - 0.5 <= a <= t_end + 0.5]
        return Window(
            n_cams, reorder_s, pub, np.array(arrival), np.array(ts_t), np.array(conf),
            np.array(err), in_win[0] if in_win else None, in_win[-1] if len(in_win) > 1 else None,
            in_win, fusion_cpu, router_cpu, t_begin, t_end,
        )

    def elapsed(self) -> float:
        return time.monotonic() - self.t_start


# ---- reporting --------------------------------------------------------------------------------


def ms(x: float) -> str:
    return f"{1e3 * x:.1f}" if np.isfinite(x) else "-"


def pct(a: np.ndarray, q: float) -> float:
    return float(np.percentile(a, q)) if a.size else float("nan")


def latency_row(w: Window, anchor_p50: float, anchor_p99: float) -> dict[str, str]:
    lat, unmatched = w.latency()
    p50, p99 = pct(lat, 50), pct(lat, 99)
    return {
        "max wait": (f"{FeederParams().max_wait_s:g} s (default)" if w.reorder_s is None
                     else f"{w.reorder_s:g} s"),
        "frames": str(lat.size),
        "p50 ms": ms(p50), "p99 ms": ms(p99), "max ms": ms(pct(lat, 100)),
        "p50 / anchor": f"{p50 / anchor_p50:.0f}x" if lat.size else "-",
        "p99 / anchor": f"{p99 / anchor_p99:.0f}x" if lat.size else "-",
        "unmatched": str(unmatched),
        "confirmed": f"{np.median(w.confirmed):.0f}" if w.confirmed.size else "-",
        "err m": f"{np.nanmedian(w.err_m):.3f}" if np.isfinite(w.err_m).any() else "-",
        "fusion CPU": f"{100 * w.fusion_cpu:.0f}%",
    }


def capacity_row(w: Window) -> dict[str, str]:
    _, lag = w.lag()
    c50, cmax = w.cycle_ms()
    pending = [int(s.info.get("pending") or 0) for s in w.statuses]
    return {
        "cameras": str(w.cams),
        "put/s": f"{w.put_rate():.0f}",
        "processed/s": f"{w.processed_rate():.0f}",
        "processed/put": f"{w.processed_ratio():.3f}",
        "lag p50 ms": ms(pct(lag, 50)), "lag p99 ms": ms(pct(lag, 99)),
        "lag slope ms/s": f"{1e3 * w.slope():+.1f}",
        "drops": str(w.drops()),
        "pending max": str(max(pending) if pending else "-"),
        "cycle ms p50/max": f"{c50:.1f}/{cmax:.1f}",
        "fusion CPU": f"{100 * w.fusion_cpu:.0f}%",
        "router CPU": f"{100 * w.router_cpu:.0f}%",
        "bench CPU": f"{100 * w.pub.process_cpu_s / max(w.t_end - w.t_begin, 1e-9):.0f}%",
        "pub late p99 ms": ms(pct(w.pub.late, 99)),
        "confirmed": f"{np.median(w.confirmed):.0f}" if w.confirmed.size else "-",
        "keeps up": "yes" if w.keeps_up() else "NO",
    }


def table(rows: list[dict[str, str]]) -> str:
    if not rows:
        return "(none)\n"
    cols = list(rows[0])
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(r[c] for c in cols) + " |" for r in rows]
    return "\n".join(out) + "\n"


def profile_summary(path: Path, n: int = 14) -> str:
    if not path.exists():
        return "(no profile written)\n"
    st = pstats.Stats(str(path))
    total = st.total_tt  # type: ignore[attr-defined]
    rows = []
    for (file, line, fn), (_, nc, tt, ct, _) in sorted(
        st.stats.items(), key=lambda kv: -kv[1][3]  # type: ignore[attr-defined]
    ):
        if not any(f"/{d}/" in file for d in ("fusion", "schemas", "bus")) or fn == "<module>" \
                or fn in ("run", "run_async", "main", "_pump"):
            continue
        rel = file.split("/main/")[-1]
        rows.append(f"| {rel}:{line} {fn} | {nc} | {tt:.2f} | {ct:.2f} | {100 * ct / total:.0f}% |")
        if len(rows) >= n:
            break
    head = (f"cProfile of fusion's loop thread ({total:.1f} s of wall time, start-up and idle "
            "included; project functions by cumulative time):\n\n")
    return head + "| function | calls | own s | cum s | cum share |\n|---|---|---|---|---|\n" + \
        "\n".join(rows) + "\n"


def write_results(text: str) -> None:
    old = RESULTS.read_text() if RESULTS.exists() else ""
    block = f"{BEGIN}\n{text.rstrip()}\n{END}\n"
    if BEGIN in old and END in old:
        head, rest = old.split(BEGIN, 1)
        new = head + block + rest.split(END, 1)[1].lstrip("\n")
    else:
        new = old.rstrip("\n") + "\n\n" + block
    RESULTS.write_text(new)


# ---- main -------------------------------------------------------------------------------------


def run(args: argparse.Namespace) -> int:
    quick = args.quick
    n_ping = 300 if quick else 1000
    lat_warm, lat_dur = (1.5, 4.0) if quick else (2.0, 10.0)
    cap_warm, cap_dur = (1.5, 4.0) if quick else (2.0, 10.0)
    steps = args.steps or (QUICK_STEPS if quick else FULL_STEPS)
    budget = 55.0 if quick else 270.0
    load0 = os.getloadavg()
    bench = Bench(args)
    lines: list[str] = []

    def say(s: str = "") -> None:
        print(s, flush=True)

    try:
        bench.start_router()
        say(f"router on {bench.endpoint}; logs in {bench.tmp}")
        rtt = bench.anchor(n_ping)
        a50, a99 = pct(rtt, 50), pct(rtt, 99)
        say(f"anchor: raw Zenoh round trip via the router, {rtt.size} x {len(check_encoder())} B: "
            f"p50 {ms(a50)} ms, p99 {ms(a99)} ms")

        lat_rows = []
        configs = (None,) if quick else (None, 0.01)
        for rw in configs:
            w = bench.window(2, rw, lat_warm, lat_dur)
            lat_rows.append(latency_row(w, a50, a99))
            say(f"latency, 2 cameras, max wait {lat_rows[-1]['max wait']}: "
                f"p50 {lat_rows[-1]['p50 ms']} ms, p99 {lat_rows[-1]['p99 ms']} ms")

        cap_rows: list[dict[str, str]] = []
        best = 0
        fails = 0
        step_cost = cap_warm + cap_dur + 4.0
        for n in steps:
            if bench.elapsed() + step_cost > budget:
                say(f"(time budget reached before {n} cameras)")
                break
            w = bench.window(n, None, cap_warm, cap_dur)
            cap_rows.append(capacity_row(w))
            r = cap_rows[-1]
            say(f"capacity {n:3d} cameras: processed {r['processed/s']}/{r['put/s']} per s, lag p50 "
                f"{r['lag p50 ms']} ms, slope {r['lag slope ms/s']} ms/s, drops {r['drops']}, "
                f"fusion CPU {r['fusion CPU']}, bench CPU {r['bench CPU']} -> {r['keeps up']}")
            if w.keeps_up():
                best = max(best, n)
                fails = 0
            else:
                fails += 1
                if fails >= 2:
                    break

        prof_text = ""
        if args.profile:
            prof = bench.tmp / "fusion.prof"
            bench.window(args.profile, None, 1.0, 6.0 if quick else 8.0, profile=prof)
            prof_text = profile_summary(prof)
            say(prof_text)

        lat_ok = bool(lat_rows) and lat_rows[0]["p99 ms"] != "-" and \
            float(lat_rows[0]["p99 ms"]) < 20.0
        verdict = (
            f"p99 at 2 cameras (default max wait) {lat_rows[0]['p99 ms']} ms vs target < 20 ms: "
            f"{'met' if lat_ok else 'NOT met'}; capacity {best} cameras vs target >= 32: "
            f"{'met' if best >= 32 else 'NOT met'}."
        )
        if len(lat_rows) > 1:
            verdict += f" With max_wait_s 0.01 the p99 is {lat_rows[1]['p99 ms']} ms."
        cmd = " ".join([".venv/bin/python", "bench/pipeline.py", *sys.argv[1:]])
        lines += [
            "## fusion over Zenoh: frame-to-tracks latency and camera capacity (issue 7)",
            "",
            f"Command: `{cmd}` — {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, 2-core "
            f"machine shared with other agents (load average {load0[0]:.1f} at the start). Router "
            "and fusion are separate processes (`python -m darkpath router|fusion`), fusion's "
            "cycle event-driven; the "
            "simulated cameras are this process (one client session shared by all cameras, one "
            "publisher each, pre-built wire bytes identical to schemas.codec.encode); 15 fps, 8 "
            "walkers on smooth paths in a 20 m square seen by every camera with its own sigma "
            "0.1 m noise; cameras evenly staggered in phase.",
            "",
            f"Anchor (same run, same router): raw Zenoh round trip of a {len(check_encoder())}-byte "
            f"BlobBatch through an echo process: p50 {ms(a50)} ms, p99 {ms(a99)} ms.",
            "",
            "Latency at 2 cameras (frame put -> first TrackSet with t >= the frame's t):",
            "",
            table(lat_rows),
            f"Capacity (fusion restarted per step; {cap_dur:g} s window after {cap_warm:g} s "
            f"warm-up; keeps up = lag slope < {1e3 * SLOPE_LIMIT:g} ms/s, processed >= "
            f"{100 * THROUGHPUT_LIMIT:.0f}% of put, no drops/late/overflow; bench CPU is this "
            "whole publisher process, % of one core):",
            "",
            table(cap_rows),
        ]
        if prof_text:
            lines += [f"Profile at {args.profile} cameras, {prof_text}"]
        lines += [f"Verdict: {verdict}", ""]
        text = "\n".join(lines)
        say()
        say(text)
        if not quick or args.write:
            write_results(text)
            say(f"(section written to {RESULTS})")
        say(f"total {bench.elapsed():.0f} s")
        return 0
    finally:
        bench.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="short windows, 3 capacity steps")
    ap.add_argument("--write", action="store_true", help="write RESULTS.md even with --quick")
    ap.add_argument("--profile", type=int, default=0, metavar="N",
                    help="also profile fusion (cProfile) at N cameras")
    ap.add_argument("--steps", type=lambda v: tuple(int(x) for x in v.split(",")), default=None,
                    help="camera counts of the capacity search, e.g. 8,16,32")
    ap.add_argument("--fusion-script", default=None,
                    help="run fusion as `python SCRIPT fusion --site ...` (to try a candidate fix)")
    ap.add_argument("--echo", metavar="ENDPOINT", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.echo:
        return echo_main(args.echo)

    def on_term(*_: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    try:
        return run(args)
    except KeyboardInterrupt:
        print("interrupted; children stopped", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

