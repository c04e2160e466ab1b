"""The fusion service: blob batches of every camera -> tracks, as they come, over Zenoh.

Subscribes ``darkpath/<site>/edge/*/blobs`` and pushes each batch into the tracker with its
arrival time. The cycle is driven by events, not a clock: after every burst of batches, and
when the wait for a late camera runs out (``Tracker.due``), the tracker processes what the
feeder releases (a frame as soon as every camera expected for its capture time has delivered,
fusion/feeder.py) and, when that changed the tracks, the TrackSet goes out on
``darkpath/<site>/tracks`` (one per frame when a burst of batches ended several); with no
input it still goes out every ``IDLE_S``. The queryable
``darkpath/<site>/tracks/**`` answers the current set (or ``tracks/<id>``), with
``history=N`` and ``particles=1``.

Time base: the tracker runs on capture times; the feeder's site clock maps the service's
monotonic clock to them (the cameras' capture times plus the time since their batches came).
"""

from __future__ import annotations

import asyncio
import time

import numpy as np
import zenoh

from darkpath.bus.bounds import site_bounds
from darkpath.bus.service import Service
from darkpath.fusion.configure import tracker_from_site
from darkpath.fusion.ids import IdReservation
from darkpath.fusion.tracker import TrackTable, UnknownTrackError
from darkpath.fusion.wire import track_set
from darkpath.schemas import keys
from darkpath.schemas.codec import encode
from darkpath.schemas.models import BlobBatch, ServiceStatus, TrackQueryReply
from darkpath.schemas.tracks import TRACK_CONFIRMED

MAX_HISTORY_QUERY = 10_000
IDLE_S = 0.25  # longest time between two track sets


class FusionService(Service):
    name = "fusion"

    async def setup(self) -> None:
        self.tracker = tracker_from_site(self.site)
        self.bounds = site_bounds(self.site)
        assert self.site.state_dir is not None
        self.ids = IdReservation(self.site.state_dir / f"fusion-{self.instance}.ids.json")
        self.tracker.resume_ids(self.ids.start())
        self.log.info("track ids resume at %d", self.tracker.next_id)
        self.seq = 0
        self.cycle_ms = 0.0
        self._wake = asyncio.Event()
        self._published = time.monotonic()
        self.last_set = track_set(self.site.site, 0, self.tracker.table(), self.epoch)
        self.tracks_pub = self.publisher(keys.tracks(self.site.site))
        self.subscribe(keys.all_blobs(self.site.site), self.on_blobs)
        self.queryable(keys.tracks_query(self.site.site), self.answer)

    def on_blobs(self, samples: list[zenoh.Sample]) -> None:
        arrival = time.monotonic()
        for s in samples:
            batch = self.decode_sample(s, BlobBatch)
            if batch is None:
                continue
            problem = self.intake_problem(batch, str(s.key_expr))
            if problem is not None:
                self.count(f"rejected.{problem}")
                self.count(f"rejected_by_camera.{keys.camera_of_blobs_key(str(s.key_expr))}")
                continue
            xy, marker, hidden, cov = batch.ground_xy, batch.marker, batch.foot_hidden, batch.ground_cov
            bbox: np.ndarray | None = batch.bbox
            inside = self.bounds.inside(xy)
            if not inside.all():  # a camera may see past the map: its other blobs still count
                self.count("rejected.outside_map", int((~inside).sum()))
                xy, marker = xy[inside], marker[inside]
                hidden = None if hidden is None else hidden[inside]
                cov = None if cov is None else cov[inside]
                bbox = None if bbox is None else bbox[inside]
            self.tracker.push(batch.camera, batch.seq, batch.t, xy, marker, hidden, batch.epoch,
                              arrival, cov, bbox)
        self.run_cycle()

    def intake_problem(self, batch: BlobBatch, key: str) -> str | None:
        """Why a decoded batch must not reach the tracker (None: it may)."""
        if batch.site != self.site.site:
            return "wrong_site"
        if batch.camera != keys.camera_of_blobs_key(key):
            return "camera_not_its_key"
        return None

    def run_cycle(self) -> None:
        """One tracker cycle at the site clock's now; publish when the tracks changed (or
        nothing went out for IDLE_S), and the set of every frame the cycle ended before its
        last (batches that came in a burst), so a recorder misses no frame."""
        wall = time.monotonic()
        now = self.tracker.feeder.clock(wall)
        if not np.isfinite(now):
            return
        before = self.tracker.table()
        t0 = time.perf_counter()
        try:
            table = self.tracker.cycle(now, on_frame=self.publish)
        except Exception:  # one bad cycle must not end the service; the next may be fine
            self.count("cycle_errors")
            if self.counters["cycle_errors"] == 1:
                self.log.exception("tracker cycle failed")
            return
        self.cycle_ms = (time.perf_counter() - t0) * 1e3
        self._wake.set()
        if table is before and wall - self._published < IDLE_S:
            return
        self.publish(table)

    def publish(self, table: TrackTable) -> None:
        self._published = time.monotonic()
        self.ids.ensure(self.tracker.next_id)
        self.seq += 1
        self.last_set = track_set(self.site.site, self.seq, table, self.epoch)
        self.tracks_pub.put(encode(self.last_set))
        self.count("out.tracks")

    async def main(self) -> None:
        assert self.stopping is not None
        while not self.stopping.is_set():
            wall = time.monotonic()
            now = self.tracker.feeder.clock(wall)
            due = self.tracker.due(now) if np.isfinite(now) else np.inf
            wait = min(max(self.tracker.feeder.wall_of(due) - wall, 0.001), IDLE_S)
            self._wake.clear()
            try:
                await asyncio.wait_for(self._wake.wait(), wait)
            except TimeoutError:
                self.run_cycle()

    def answer(self, query: zenoh.Query) -> None:
        params = query.parameters
        track_id = keys.track_id_of_key(str(query.key_expr))
        n_hist = int(params.get("history") or 0)
        if n_hist < 0 or n_hist > MAX_HISTORY_QUERY:
            raise ValueError(f"history must be in 0..{MAX_HISTORY_QUERY}")
        want_particles = str(params.get("particles") or "0").lower() in ("1", "true", "yes")
        ts = self.last_set
        if track_id is not None:
            idx = np.flatnonzero(ts.ids == track_id)
            if idx.size == 0:
                raise ValueError(f"no track with id {track_id}")
            ts = ts.select(idx)
        history, particles = {}, {}
        for tid in ts.ids.tolist():
            try:
                if n_hist:
                    history[tid] = self.tracker.history(tid, n_hist)[:, :3].astype(np.float64)
                if want_particles:
                    particles[tid] = self.tracker.particles(tid)
            except UnknownTrackError:
                continue
        reply = TrackQueryReply(tracks=ts, history=history, particles=particles)
        key = keys.tracks(self.site.site) if track_id is None else keys.track(self.site.site, track_id)
        query.reply(key, encode(reply))

    def status_info(self) -> dict[str, float | int | str | None]:
        c = self.tracker.counters
        return {
            "cycle_ms": round(self.cycle_ms, 3),
            "tracks": len(self.last_set),
            "confirmed": int((self.last_set.status == TRACK_CONFIRMED).sum()),
            "measurements_in": c.get("measurements_in", 0),
            "measurements_dropped": c.get("measurements_dropped", 0),
            "pending": self.tracker.n_pending,
        }

    def status_message(self) -> ServiceStatus:
        msg = super().status_message()
        msg.counters.update({f"tracker.{k}": int(v) for k, v in self.tracker.counters.items()})
        feeder = self.tracker.feeder
        for cam, drops in feeder.drops.items():
            msg.counters.update({f"tracker.{cam}.{why}": n for why, n in drops.items()})
        msg.counters.update({f"tracker.{cam}.to_history": n for cam, n in feeder.to_history.items()})
        msg.counters.update({f"tracker.{cam}.ahead_ms": round(1e3 * s) for cam, s in feeder.ahead.items()})
        msg.counters.update({f"tracker.{cam}.missing": n for cam, n in feeder.missing().items()})
        return msg
