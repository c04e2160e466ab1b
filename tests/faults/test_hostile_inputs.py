"""Hostile and malformed input on every key of a secured site (real processes on loopback).

One run of router, fusion, scorer and bridge while a camera sees a person walking: malformed
payloads (hypothesis) on blobs, tracks, roles and intercepts; float32 overflow and NaN; a
camera flooding its key; a batch stamped 9.5 s ahead; hostile intercept targets. Each phase
asserts the services stayed up, published tracks and status without a gap over 2 s, counted
what they dropped, and that the walker's track and the robot's goals were not lost or poisoned.
"""

from __future__ import annotations

import math
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import msgpack
import numpy as np
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from darkpath.bridge.cdr import decode_pose_stamped
from darkpath.schemas import keys
from darkpath.schemas.arrays import array_to_wire
from darkpath.schemas.codec import encode
from darkpath.schemas.config import load_site
from darkpath.schemas.models import SCHEMA_VERSION, InterceptTarget, ServiceStatus, TrackSet
from tests.faults.harness import Watch, blob_batch, client, rss_mb, secure_site, walker
from tests.services.procs import services

SITE = "t"
ROOT = Path(__file__).resolve().parents[2]
MAX_GAP_S = 2.0
FLOOD_S = 10.0
RESULTS: dict[str, object] = {}

floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.just(1e39), st.just(-1e39),
                   st.integers(-2**63, 2**64 - 1))
json_like = st.recursive(
    st.one_of(st.none(), st.booleans(), floats, st.text(max_size=8), st.binary(max_size=16)),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=12,
)
arrays = st.fixed_dictionaries({
    "dtype": st.sampled_from(["<f8", "<f4", "<f2", "<i8", "|u1", "<c16", "<f16", "O", "zz"]),
    "shape": st.lists(st.integers(-1, 5), max_size=3),
    "data": st.binary(max_size=64),
})
FIELDS = ["site", "camera", "seq", "t", "epoch", "image_size", "ground_xy", "bbox", "foot_px",
          "area_px", "area_m2", "marker", "foot_hidden", "ids", "mean", "track_id", "role", "x", "y",
          "t_target", "covert_score", "confirmed"]


def envelope(kind: object, data: object, v: object = SCHEMA_VERSION) -> bytes:
    return msgpack.packb({"v": v, "kind": kind, "data": data}, use_bin_type=True)


payloads = st.one_of(
    st.binary(max_size=200),
    json_like.map(lambda d: msgpack.packb(d, use_bin_type=True)),
    st.tuples(st.sampled_from(["blobs", "tracks", "role", "intercept", "status", "nope", 3]),
              st.dictionaries(st.sampled_from(FIELDS), st.one_of(json_like, arrays), max_size=10),
              st.sampled_from([SCHEMA_VERSION, SCHEMA_VERSION, 0, "1"]))
    .map(lambda a: envelope(*a)),
)


def raw_blobs(cam: str, t: float, xy: list[list[float]]) -> bytes:
    arr = np.array(xy, dtype=np.float64)
    n = len(arr)
    cols = {"ground_xy": arr, "bbox": np.zeros((n, 4)), "foot_px": np.zeros((n, 2)),
            "area_px": np.full(n, 500.0), "area_m2": np.full(n, 0.3), "marker": np.zeros(n)}
    data = {"site": SITE, "camera": cam, "seq": 1, "t": t, "image_size": [640, 480],
            **{k: array_to_wire(v) for k, v in cols.items()}}
    return envelope("blobs", data)


def raw_intercept(x: float, y: float, t: float, t_target: float) -> bytes:
    return envelope("intercept", {"site": SITE, "t": t, "t_target": t_target, "track_id": 1, "x": x,
                                  "y": y, "covert_score": 0.9, "confirmed": True})


def fuzz(session: zenoh.Session, key: str, n: int) -> int:
    sent = [0]

    @settings(max_examples=n, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(payloads)
    def send(payload: bytes) -> None:
        session.put(key, payload)
        sent[0] += 1
        time.sleep(0.001)

    send()
    return sent[0]


def test_hostile_inputs_leave_the_site_working(tmp_path: Path) -> None:
    site_file = secure_site(tmp_path / "site", robot=True)
    site = load_site(site_file)
    specs = [(f"{s}/main", [s, "--site", str(site_file), "--id", "main"])
             for s in ("fusion", "scorer", "bridge")]
    watch = Watch()
    stop = threading.Event()
    with services(site_file, *specs, timeout=150) as procs, client(site, "operator") as op, \
            client(site, "camera-c0") as cam0, client(site, "camera-c1") as cam1, \
            client(site, "core") as core:
        subs = [op.declare_subscriber(keys.tracks(SITE), watch.on("tracks", TrackSet)),
                op.declare_subscriber(keys.status(SITE, "fusion", "main"), watch.on("fusion", ServiceStatus)),
                op.declare_subscriber(keys.status(SITE, "bridge", "main"), watch.on("bridge", ServiceStatus)),
                op.declare_subscriber(keys.status(SITE, "scorer", "main"), watch.on("scorer", ServiceStatus)),
                op.declare_subscriber("goal_pose", watch.on("goal", None, keep_raw=True))]
        fusion_pid = procs["fusion/main"].p.pid
        th = threading.Thread(target=walker, args=(SITE, "c1", stop, cam1), daemon=True)
        th.start()
        time.sleep(4.0)
        rss0 = rss_mb(fusion_pid)

        def walker_ids() -> set[int]:
            with watch.lock:
                ts = watch.last.get("tracks")
            if ts is None:
                return set()
            near = np.abs(ts.mean[:, 1] - 2.0) < 0.6
            return set(ts.ids[near & (ts.status == 1)].tolist())

        ids0 = walker_ids()
        assert ids0, ("the walker is tracked before the faults", procs["fusion/main"].output[-3000:])
        phases: dict[str, tuple[float, float]] = {}
        ids_by_phase: dict[str, set[int]] = {}

        def phase(name: str, run: Callable[[], object]) -> None:
            t0 = time.monotonic()
            RESULTS[name] = run()
            time.sleep(1.5)
            phases[name] = (t0, time.monotonic())
            ids_by_phase[name] = walker_ids()

        # 1. malformed payloads on every key each identity may write
        phase("fuzz", lambda: {
            "blobs": fuzz(cam0, keys.blobs(SITE, "c0"), 300),
            "tracks": fuzz(core, keys.tracks(SITE), 150),
            "intercept": fuzz(core, keys.intercept(SITE), 150),
            "roles": fuzz(op, keys.roles(SITE), 150),
        })
        # 2. float32 overflow, NaN and a point far outside the map
        now = time.time()
        bad = [raw_blobs("c0", now, [[1e39, 1.0]]), raw_blobs("c0", now, [[float("nan"), 1.0]]),
               raw_blobs("c0", now, [[1e9, 1e9]]), raw_blobs("c0", float("inf"), [[1.0, 1.0]]),
               raw_blobs("c1", now, [[1.0, 1.0]])]  # c1's name on c0's key
        phase("overflow", lambda: [cam0.put(keys.blobs(SITE, "c0"), b) for b in bad] and len(bad))

        # 3. one camera floods its key (from its own process: tests/faults/flood.py)
        def flood() -> int:
            argv = [sys.executable, "-m", "tests.faults.flood", str(site_file), "c0", str(FLOOD_S)]
            run = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=FLOOD_S + 60,
                                 check=True)
            return int(run.stdout.split()[-1])

        phase("flood", flood)
        rss_flood = rss_mb(fusion_pid)
        ids_flood = walker_ids()
        # 4. hostile intercept targets (the scorer's identity; a camera's is refused by the router)
        now = time.time()
        hostile = [raw_intercept(float("nan"), 1.0, now, now + 3), raw_intercept(1e39, 1.0, now, now + 3),
                   raw_intercept(1e9, 1.0, now, now + 3), raw_intercept(1.0, 1.0, now, now + 1e6),
                   raw_intercept(1.0, 1.0, now, now - 5), raw_intercept(1.0, 1.0, now - 3600, now - 3597),
                   raw_intercept(1.0, 1.0, now + 3600, now + 3603)]
        valid = encode(InterceptTarget(site=SITE, t=now, t_target=now + 3, track_id=1, x=2.5, y=1.5,
                                       covert_score=0.9))

        def intercepts() -> int:
            core.put(keys.intercept(SITE), valid)  # the site's clock, as the bridge learns it
            time.sleep(0.06)
            for b in hostile:
                core.put(keys.intercept(SITE), b)
                cam0.put(keys.intercept(SITE), valid)
                time.sleep(0.06)
            core.put(keys.intercept(SITE), valid)
            return len(hostile)

        phase("intercepts", intercepts)
        # 5. a batch stamped 9.5 s ahead
        phase("future", lambda: cam0.put(keys.blobs(SITE, "c0"), encode(
            blob_batch(SITE, "c0", 10**6, time.time() + 9.5, np.zeros((0, 2))))) or 1)
        time.sleep(3.0)
        ids_end = walker_ids()
        alive = {n: p.p.poll() is None for n, p in procs.items()}
        stop.set()
        th.join(5)
        for s in subs:
            s.undeclare()
    gaps = {name: {w: round(watch.max_gap(w, a, b), 2) for w in ("tracks", "fusion")}
            for name, (a, b) in phases.items()}
    fusion_status = watch.last["fusion"].counters
    bridge_status = watch.last["bridge"].counters
    goals = [decode_pose_stamped(g) for g in watch.raw["goal"]]
    counted = ("invalid", "rejected", "dropped", "bridge_dropped", "cycle", "goals", "in.")
    RESULTS.update(gaps=gaps, rss_mb=(round(rss0), round(rss_flood)), ids=(ids0, ids_by_phase, ids_end),
                   fusion={k: v for k, v in fusion_status.items() if k.startswith(counted)},
                   bridge={k: v for k, v in bridge_status.items() if k.startswith(counted)},
                   goals=[(round(g.x, 2), round(g.y, 2)) for g in goals])
    print("\nfault run:", RESULTS)
    assert all(alive.values()), alive
    for name, g in gaps.items():
        assert max(g.values()) < MAX_GAP_S, (name, gaps)
    assert rss_flood - rss0 < 200, RESULTS["rss_mb"]
    assert fusion_status["invalid"] >= 100, fusion_status
    assert fusion_status.get("rejected.outside_map", 0) >= 1
    assert fusion_status.get("rejected.camera_not_its_key", 0) == 1
    assert goals and all(math.isfinite(g.x) and math.isfinite(g.y) for g in goals)
    # goals: the valid target, and the scorer's own for whom it alerted on; never a hostile one
    places = {(round(g.x, 2), round(g.y, 2)) for g in goals}
    assert (2.5, 1.5) in places and (1.0, 1.0) not in places, places
    assert all(-2 <= g.x <= 7 and -2 <= g.y <= 6 for g in goals), "inside the map plus its margin"
    assert bridge_status.get("rejected.bad_time", 0) == 2
    assert bridge_status.get("rejected.stale", 0) == 1 and bridge_status.get("rejected.future", 0) == 1
    assert bridge_status.get("rejected.outside_map", 0) >= 1
    assert ids0 & ids_flood, "the walker keeps its track id through fuzz, overflow and flood"
    # the 9.5 s jump is judged per camera by fusion's feeder; here: fusion stays up and publishing
