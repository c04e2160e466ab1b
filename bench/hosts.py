"""Benchmark: frame -> track latency across hosts (network namespaces) beside one host.

    .venv/bin/python bench/hosts.py [--seconds 8] [--rounds 2]

In one run (root; Linux network namespaces, tests/multihost/netns.py): a core namespace runs
``darkpath router`` and ``darkpath fusion`` (its event-driven cycle) and a collector;
2 simulated cameras (bench/pipeline.py's walkers and wire bytes, 15 fps, 8 blobs each,
capture time = time.time() at the put) are published either from the core namespace itself
(one host: the anchor) or from a camera namespace across a veth pair and a bridge (across
hosts), alternately, ``--rounds`` times each, against the same router and fusion. The
namespaces share the machine's clock, so a frame's latency is the arrival at the collector of
the first TrackSet with t >= the frame's capture time, minus that capture time; the blob's own
one-way time (arrival of the BlobBatch at the collector minus its capture time) is shown too.
The first 2 s of each window (track confirmation) are not measured.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml
import zenoh

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "bench"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from pipeline import SITE, CameraEncoder, Walkers, client_config, publish  # noqa: E402

from darkpath.schemas import keys  # noqa: E402
from darkpath.schemas.codec import decode  # noqa: E402
from darkpath.schemas.models import BlobBatch, TrackSet  # noqa: E402
from tests.multihost.netns import Hosts, stop, unavailable  # noqa: E402

WARMUP_S = 2.0
PORT = 7447


def publish_main(endpoint: str, seconds: float, window: int) -> int:
    with zenoh.open(client_config(endpoint)) as session:
        names = [f"w{window}cam0", f"w{window}cam1"]  # new cameras per window: seq restarts
        pubs = [session.declare_publisher(keys.blobs(SITE, n)) for n in names]
        time.sleep(1.0)  # the subscriptions reach this session
        publish(pubs, [CameraEncoder(n) for n in names], Walkers(), seconds,
                np.random.default_rng(3))
        time.sleep(0.5)
    return 0


def collect_main(endpoint: str, seconds: float, out: str) -> int:
    lock = threading.Lock()
    blobs: list[tuple[float, float]] = []
    tracks: list[tuple[float, float]] = []

    def on_blobs(s: zenoh.Sample) -> None:
        now = time.time()
        b = decode(s.payload.to_bytes(), BlobBatch)
        with lock:
            blobs.append((b.t, now))

    def on_tracks(s: zenoh.Sample) -> None:
        now = time.time()
        ts = decode(s.payload.to_bytes(), TrackSet)
        with lock:
            tracks.append((ts.t, now))

    with zenoh.open(client_config(endpoint)) as session:
        subs = [session.declare_subscriber(keys.all_blobs(SITE), on_blobs),
                session.declare_subscriber(keys.tracks(SITE), on_tracks)]
        time.sleep(seconds)
        for sub in subs:
            sub.undeclare()
    with lock:
        np.savez(out, blobs=np.array(blobs).reshape(-1, 2), tracks=np.array(tracks).reshape(-1, 2))
    return 0


def latencies(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(frame -> track latency, blob one-way time), seconds, of the measured frames."""
    d = np.load(path)
    blobs, tracks = d["blobs"], d["tracks"]
    ft = blobs[:, 0]
    sel = ft >= ft.min() + WARMUP_S
    ft, one_way = ft[sel], blobs[sel, 1] - blobs[sel, 0]
    order = np.argsort(tracks[:, 1], kind="stable")
    arr, tt = tracks[order, 1], np.maximum.accumulate(tracks[order, 0])
    idx = np.searchsorted(tt, ft, side="left")
    ok = idx < arr.size
    return arr[idx[ok]] - ft[ok], one_way


def run(seconds: float, rounds: int) -> int:
    reason = unavailable()
    if reason:
        print(f"cannot run: {reason}")
        return 2
    net = Hosts(1).up()
    procs: list[subprocess.Popen[bytes]] = []
    tmp = Path(tempfile.mkdtemp(prefix="dp-hosts-"))
    ep = f"tcp/{net.core_ip}:{PORT}"
    try:
        from darkpath.scorer.grid import OccupancyGrid, save_map

        save_map(OccupancyGrid(np.zeros((200, 200), bool), 0.1, (0.0, 0.0)), tmp / "map.yaml")
        site = tmp / "site.yaml"
        site.write_text(yaml.safe_dump({
            "site": SITE, "zenoh": {"connect": [ep], "router_listen": [ep]},
            "map": {"path": "map.yaml"}, "robot": {"enabled": False}}))
        py = [sys.executable, "-m", "darkpath"]
        for name in ("router", "fusion"):
            procs.append(net.popen(net.core, [*py, name, "--site", str(site), "--id", "main"],
                                   tmp / f"{name}.log"))
            time.sleep(3.0)
        time.sleep(3.0)
        me = [sys.executable, str(Path(__file__).resolve())]
        rows: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {"one host": [], "across hosts": []}
        for r in range(rounds):
            for label, ns in (("one host", net.core), ("across hosts", net.cams[0])):
                out = tmp / f"{label.replace(' ', '_')}{r}.npz"
                col = net.popen(net.core, [*me, "collect", ep, str(seconds + 3.0), str(out)],
                                tmp / "collect.log")
                time.sleep(1.0)
                window = 2 * r + (ns != net.core)
                pub = net.popen(ns, [*me, "publish", ep, str(seconds), str(window)],
                                tmp / "publish.log")
                pub.wait(seconds + 30)
                col.wait(30)
                rows[label].append(latencies(out))
        print(f"frame -> track latency, 2 cameras x 15 fps, event-driven fusion, {rounds} x "
              f"{seconds:g} s windows each (first {WARMUP_S:g} s of a window not measured)")
        print("| where the cameras are | frames | p50 ms | p99 ms | max ms | blob one-way p50 ms | "
              "blob one-way p99 ms |")
        print("|---|---|---|---|---|---|---|")
        p50, p99 = {}, {}
        for label, got in rows.items():
            lat = np.concatenate([g[0] for g in got]) * 1e3
            ow = np.concatenate([g[1] for g in got]) * 1e3
            p50[label], p99[label] = float(np.percentile(lat, 50)), float(np.percentile(lat, 99))
            print(f"| {label} | {lat.size} | {np.percentile(lat, 50):.1f} | "
                  f"{np.percentile(lat, 99):.1f} | {lat.max():.1f} | {np.percentile(ow, 50):.2f} | "
                  f"{np.percentile(ow, 99):.2f} |")
        print(f"ratio across / one host: p50 {p50['across hosts'] / p50['one host']:.2f}, "
              f"p99 {p99['across hosts'] / p99['one host']:.2f}")
        return 0
    finally:
        stop(procs)
        net.down()


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "publish":
        return publish_main(sys.argv[2], float(sys.argv[3]), int(sys.argv[4]))
    if len(sys.argv) > 1 and sys.argv[1] == "collect":
        return collect_main(sys.argv[2], float(sys.argv[3]), sys.argv[4])
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=8.0, help="publishing window")
    ap.add_argument("--rounds", type=int, default=2, help="windows per placement, alternated")
    args = ap.parse_args()
    return run(args.seconds, args.rounds)


if __name__ == "__main__":
    sys.exit(main())
