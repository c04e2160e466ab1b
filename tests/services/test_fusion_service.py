"""fusion over a real Zenoh session: blobs in, tracks out, the tracks queryable."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from darkpath.bus.session import open_session
from darkpath.commands.status import live_services
from darkpath.fusion.configure import tracker_from_site
from darkpath.schemas import keys
from darkpath.schemas.codec import decode, encode
from darkpath.schemas.config import load_site
from darkpath.schemas.models import BlobBatch, ServiceStatus, TrackQueryReply, TrackSet
from darkpath.scorer.offline import read_tracks_csv
from tests.services.procs import services, wait_for


def batch(site: str, cam: str, seq: int, t: float, xy: np.ndarray, marker: np.ndarray) -> BlobBatch:
    n = len(xy)
    return BlobBatch(site=site, camera=cam, seq=seq, t=t, image_size=(640, 480), ground_xy=xy,
                     bbox=np.zeros((n, 4)), foot_px=np.zeros((n, 2)), area_px=np.full(n, 500.0),
                     area_m2=np.full(n, 0.3), marker=marker)


def test_fusion_tracks_two_walkers_and_answers_queries(site_file: Path) -> None:
    site = load_site(site_file)
    argv = ["fusion", "--site", str(site_file), "--id", "main"]
    got: list[TrackSet] = []
    lock = threading.Lock()

    def on_tracks(sample: zenoh.Sample) -> None:
        with lock:
            got.append(decode(sample.payload.to_bytes(), TrackSet))

    rng = np.random.default_rng(1)
    with services(site_file, ("fusion/main", argv)) as procs, open_session(site.zenoh) as session:
        sub = session.declare_subscriber(keys.tracks(site.site), on_tracks)
        fps, n = 15.0, 75
        t0 = time.time()
        for k in range(n):
            t = t0 + k / fps
            truth = np.array([[1.0 + 0.8 * k / fps, 1.0], [4.0, 3.5 - 0.5 * k / fps]])
            for cam, skew in (("cam0", 0.0), ("cam1", 0.01)):
                xy = truth + rng.normal(0, 0.1, truth.shape)
                session.put(keys.blobs(site.site, cam),
                            encode(batch(site.site, cam, k, t + skew, xy, np.array([0.9, 0.0]))))
            if k >= 5:  # a camera whose clock jumped 30 s ahead: its batches alone are dropped
                session.put(keys.blobs(site.site, "cam2"),
                            encode(batch(site.site, "cam2", k, t + 30.0, truth, np.zeros(2))))
            if k == 10:  # a duplicate, a stale batch and junk: counted, dropped, never fatal
                session.put(keys.blobs(site.site, "cam0"),
                            encode(batch(site.site, "cam0", 3, t0, truth, np.zeros(2))))
                session.put(keys.blobs(site.site, "cam0"),
                            encode(batch(site.site, "cam0", 999, t - 60.0, truth, np.zeros(2))))
                session.put(keys.blobs(site.site, "cam1"), b"\x93junk")
            time.sleep(max(0.0, t0 + (k + 1) / fps - time.time()))
        time.sleep(0.4)
        replies = list(session.get(keys.tracks_query(site.site) + "?history=10;particles=1", timeout=3))
        sub.undeclare()
        rows = [r for r in live_services(site, 2.0) if r["service"] == "fusion"]
        assert procs["fusion/main"].p.poll() is None
    ok = [r.ok for r in replies if r.ok is not None]
    assert len(ok) == 1
    reply = decode(ok[0].payload.to_bytes(), TrackQueryReply)
    confirmed = reply.tracks.select(reply.tracks.status == 1)
    assert len(confirmed) == 2, confirmed.rows()
    end_truth = np.array([[1.0 + 0.8 * (n - 1) / fps, 1.0], [4.0, 3.5 - 0.5 * (n - 1) / fps]])
    d = np.linalg.norm(confirmed.mean[:, None, :] - end_truth[None], axis=2).min(axis=0)
    assert np.all(d < 0.5), d
    friendly = confirmed.friendly[np.argmin(np.linalg.norm(confirmed.mean - end_truth[0], axis=1))]
    assert friendly > 0.5, "the marker-wearing walker must carry friendly evidence"
    for tid in confirmed.ids.tolist():
        assert reply.history[tid].shape[1] == 3 and 1 <= len(reply.history[tid]) <= 10
        assert reply.particles[tid].ndim == 2 and reply.particles[tid].shape[1] == 2
    with lock:
        assert len(got) > 20 and got[-1].seq > got[0].seq
    status = rows[0]["status"]
    assert isinstance(status, ServiceStatus)
    counters = status.counters
    assert counters["invalid"] >= 1
    assert counters["tracker.batches_duplicate"] >= 1 and counters["tracker.batches_late"] >= 1
    assert counters["tracker.cam2.future"] >= 60 and counters["tracker.cam2.ahead_ms"] > 29_000
    assert "tracker.cam0.future" not in counters and "tracker.cam1.future" not in counters


def test_query_one_track_and_bad_parameters(site_file: Path) -> None:
    site = load_site(site_file)
    argv = ["fusion", "--site", str(site_file), "--id", "main"]
    with services(site_file, ("fusion/main", argv)), open_session(site.zenoh) as session:
        t0 = time.time()
        for k in range(30):
            xy = np.array([[2.0 + 0.02 * k, 2.0]])
            session.put(keys.blobs(site.site, "cam0"),
                        encode(batch(site.site, "cam0", k, t0 + k / 15, xy, np.zeros(1))))
            time.sleep(1 / 15)
        time.sleep(0.3)

        def query(sel: str) -> list[zenoh.Reply]:
            return list(session.get(sel, timeout=3))

        def body_of(reply: zenoh.Reply) -> TrackQueryReply:
            assert reply.ok is not None, reply.err
            return decode(reply.ok.payload.to_bytes(), TrackQueryReply)

        all_ = body_of(query(keys.tracks_query(site.site))[0])
        assert len(all_.tracks) >= 1
        tid = int(all_.tracks.ids[0])
        one = query(keys.track(site.site, tid) + "?history=5")
        body = body_of(one[0])
        assert body.tracks.ids.tolist() == [tid] and len(body.history[tid]) <= 5
        missing = query(keys.track(site.site, 987654))
        assert missing and missing[0].err is not None
        bad = query(keys.tracks_query(site.site) + "?history=-3")
        assert bad and bad[0].err is not None


def test_record_writes_confirmed_tracks(site_file: Path, tmp_path: Path) -> None:
    import csv as csv_mod

    from tests.services.procs import Proc

    site = load_site(site_file)
    out = tmp_path / "tracks.csv"
    with services(site_file, ("fusion/main", ["fusion", "--site", str(site_file), "--id", "main"])), \
            open_session(site.zenoh) as session:
        rec = Proc(["darkpath", "record", "--site", str(site_file), "--out", str(out), "--duration", "6"])
        assert wait_for(lambda: "recording" in rec.output, 15)
        t0 = time.time()
        for k in range(45):
            xy = np.array([[1.0 + 0.03 * k, 2.0]])
            session.put(keys.blobs(site.site, "cam0"),
                        encode(batch(site.site, "cam0", k, t0 + k / 15, xy, np.zeros(1))))
            time.sleep(1 / 15)
        assert rec.p.wait(15) == 0
        rec.t.join(2)
    with out.open() as fh:
        rows = list(csv_mod.DictReader(fh))
    assert rows and set(rows[0]) == {"t", "track_id", "x", "y", "role"}
    assert len({r["track_id"] for r in rows}) == 1 and all(r["role"] == "unknown" for r in rows)
    assert abs(float(rows[-1]["x"]) - (1.0 + 0.03 * 44)) < 0.5
    assert "rows from" in rec.output
    # the track's past (its initiation cluster) is recorded too: the walker from his first
    # blob on (a track is first reported initiation.min_span_s later), each time once
    t = np.array([float(r["t"]) for r in rows])
    assert tracker_from_site(site).params.initiation.min_span_s > 1.5 / 15
    assert t.min() < t0 + 0.5 / 15
    assert len(np.unique(np.round(t, 3))) == len(t)
    tracks = read_tracks_csv(out)
    assert len(tracks[int(rows[0]["track_id"])].t) == len(rows)
