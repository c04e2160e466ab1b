"""The fusion service: blob batches of every camera -> tracks, as they come, over Zenoh.

Subscribes ``darkpath/<site>/edge/*/blobs`` and pushes each batch into the tracker with its
arrival time. The cycle is driven by events, not a clock: after every burst of batches, and
when the wait for a late camera runs out (``Tracker.due``), the tracker processes what the
feeder releases (a frame as soon as every camera expected for its capture time has delivered,
fusion/feeder.py) and, when that changed the tracks, the TrackSet goes out on
``darkpath/<site>/tracks``; with no input it still goes out every ``IDLE_S``. The queryable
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

from darkpath.bus.service import Service
from darkpath.fusion.configure import tracker_from_site
from darkpath.fusion.tracker import TrackTable, UnknownTrackError
from darkpath.schemas import keys
from darkpath.schemas.codec import encode
from darkpath.schemas.models import BlobBatch, ServiceStatus, TrackQueryReply, TrackSet
from darkpath.schemas.tracks import TRACK_COLUMNS, TRACK_CONFIRMED

MAX_HISTORY_QUERY = 10_000
IDLE_S = 0.25  # longest time between two track sets


def track_set(site: str, seq: int, table: TrackTable) -> TrackSet:
    """The wire form of a tracker table: the same columns (schemas.tracks.TRACK_COLUMNS)."""
    t = float(table.time) if np.isfinite(table.time) else 0.0
    return TrackSet(site=site, seq=seq, t=t, past=table.past,
                    **{k: getattr(table, k) for k in TRACK_COLUMNS})


class FusionService(Service):
    name = "fusion"

    async def setup(self) -> None:
        self.tracker = tracker_from_site(self.site)
        self.seq = 0
        self.cycle_ms = 0.0
        self._wake = asyncio.Event()
        self._published = time.monotonic()
        self.last_set = track_set(self.site.site, 0, self.tracker.table())
        self.tracks_pub = self.publisher(keys.tracks(self.site.site))
        self.subscribe(keys.all_blobs(self.site.site), self.on_blobs)
        self.queryable(keys.tracks_query(self.site.site), self.answer)

    def on_blobs(self, samples: list[zenoh.Sample]) -> None:
        arrival = time.monotonic()
        for s in samples:
            batch = self.decode_sample(s, BlobBatch)
            if batch is None:
                continue
            if batch.site != self.site.site:
                self.count("wrong_site")
                continue
            self.tracker.push(batch.camera, batch.seq, batch.t, batch.ground_xy, batch.marker,
                              batch.foot_hidden, batch.epoch, arrival)
        self.run_cycle()

    def run_cycle(self) -> None:
        """One tracker cycle at the site clock's now; publish when the tracks changed (or
        nothing went out for IDLE_S)."""
        wall = time.monotonic()
        now = self.tracker.feeder.clock(wall)
        if not np.isfinite(now):
            return
        before = self.tracker.table()
        t0 = time.perf_counter()
        table = self.tracker.cycle(now)
        self.cycle_ms = (time.perf_counter() - t0) * 1e3
        self._wake.set()
        if table is before and wall - self._published < IDLE_S:
            return
        self._published = wall
        self.seq += 1
        self.last_set = track_set(self.site.site, self.seq, table)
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
        msg.counters.update({f"tracker.{cam}.ahead_ms": round(1e3 * s) for cam, s in feeder.ahead.items()})
        return msg
