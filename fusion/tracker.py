"""The multi-camera particle-filter tracker: the paper's loop over components handed to it.

Usage (pure, no I/O)::

    tracker = Tracker(TrackerParams())
    tracker.push("cam0", seq, t_capture, xy, marker)   # any order; False = dropped
    table = tracker.cycle(now)                          # whenever a batch came or a wait ran out

The components, each a small class given to the constructor (defaults built from the params):
the feeder (feeder.py: checks, orders and releases the cameras' batches), the track store
(store.py: the particle bank and the per-track rows), the predictor (eq. 19), the associator
(the 1.5σ gate, association.py), the updater (eq. 20 and resampling), the deleter
(confirmation, the τ rule, duplicates) and the initiator (K-of-N clusters of leftovers).

``cycle(now)`` takes from the feeder the batches that are complete at site clock ``now`` and
runs, in capture-time order, per group of batches within ``time_slot_s``: predict, then per
batch associate and collect its hits, then update and resample once. The paper's "frame" (for
τ, K-of-N and confirmation) is ``frame_s`` of capture time: at its end the deleter judges the
tracks, the initiator starts tracks from the frame's leftovers of all cameras, and every track
takes one history sample. A batch older than a filter (it came after the others went on) is
compared with the filter's particles moved back by velocity × lag, and counted as out of
order. A batch too old for the filters (older than ``feeder.max_batch_age_s``: an outage's
backlog) refines the tracks' history samples of its capture time instead (late.py). A track
born from an initiation cluster keeps the cluster's points as its history
before its first sample, and the first table in which it is reported hands them on once
(``TrackTable.past``, fusion/past.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from darkpath.fusion import kernels
from darkpath.fusion.association import Associator
from darkpath.fusion.bank import ParticleBank
from darkpath.fusion.deletion import Deleter
from darkpath.fusion.errors import FusionInputError
from darkpath.fusion.feeder import DROP_REASONS, Batch, Feeder, parse_batch
from darkpath.fusion.initiation import Initiator, unexplained
from darkpath.fusion.late import refine_history
from darkpath.fusion.occlusion import OcclusionHold
from darkpath.fusion.params import TrackerParams
from darkpath.fusion.predictor import Predictor
from darkpath.fusion.store import TrackStore, TrackTable, UnknownTrackError
from darkpath.fusion.updater import Updater

COUNTERS = (
    "batches_in",
    "batches_accepted",
    *(f"batches_{r}" for r in DROP_REASONS),
    "batches_processed",
    "batches_out_of_order",
    "batches_to_history",
    "measurements_to_history",
    "measurements_in",
    "measurements_dropped",
    "measurements_associated",
    "measurements_explained",
    "tracks_started",
    "tracks_deleted",
    "tracks_merged",
    "tracks_stitched",
    "tracks_held",
    "births_dropped",
    "cycles",
)


@dataclass
class _Frame:
    """The open frame: since when, each filter's best log marginal likelihood, leftovers."""

    start: float
    lml: np.ndarray
    left: list[Batch] = field(default_factory=list)


class Tracker:
    """Online multi-target tracker; see the module docstring."""

    def __init__(
        self,
        params: TrackerParams | None = None,
        *,
        feeder: Feeder | None = None,
        store: TrackStore | None = None,
        predictor: Predictor | None = None,
        associator: Associator | None = None,
        updater: Updater | None = None,
        deleter: Deleter | None = None,
        initiator: Initiator | None = None,
        occlusion: OcclusionHold | None = None,
    ) -> None:
        self.params = p = params or TrackerParams()
        f = p.filter
        kernels.warm_up(np.dtype(f.dtype))
        if store is None:
            bank = ParticleBank(f.particles, f.motion_model, 16, np.dtype(f.dtype).type,
                                f.manoeuvre_fraction, f.manoeuvre_scale, seed=f.seed)
            store = TrackStore(bank, p)
        self.store = store
        self.bank = store.bank
        self.feeder = Feeder(p.feeder) if feeder is None else feeder
        self.predictor = Predictor(f.process_noise, p.time_slot_s) if predictor is None else predictor
        self.associator = Associator(p.gate, p.marker) if associator is None else associator
        self.updater = Updater(p.gate.sigma, f.resample_ess_fraction, p.hidden,
                               p.deletion.log_lik_threshold) if updater is None else updater
        self.deleter = Deleter(p.deletion) if deleter is None else deleter
        self.initiator = Initiator(p.initiation, p.gate.sigma) if initiator is None else initiator
        self.occlusion = occlusion  # None: nobody is held (off, or no camera geometry)
        self.counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self.horizon = -math.inf  # newest capture time processed
        self._frame: _Frame | None = None
        self._last_cutoff = -math.inf
        self._table = TrackTable.empty()

    def push(
        self,
        camera: str,
        seq: int,
        t: float,
        xy: np.ndarray,
        marker: np.ndarray | None = None,
        foot_hidden: np.ndarray | None = None,
        epoch: int = 0,
        arrival: float | None = None,
        ground_cov: np.ndarray | None = None,
        bbox: np.ndarray | None = None,
    ) -> bool:
        """Hand one camera frame to the feeder: ``xy`` (M, 2) ground metres, ``marker`` (M,)
        scores in [0, 1] (None: zeros), ``foot_hidden`` (M,) bool (None: none hidden), the
        camera's ``epoch``, when it arrived on the caller's clock (None: at ``t``),
        ``ground_cov`` (M, 2, 2) each measurement's covariance (None: σ_m² I) and ``bbox``
        (M, 4) each blob's image box (None: unknown; the occlusion hold needs it).
        Returns False (and counts why) when the batch is dropped."""
        c = self.counters
        c["batches_in"] += 1
        parsed = parse_batch(camera, seq, t, xy, marker, foot_hidden, epoch, ground_cov, bbox)
        batch = None if isinstance(parsed, int) else parsed
        m = parsed if isinstance(parsed, int) else parsed.xy.shape[0]
        if batch is not None:
            c["measurements_in"] += m
        why = self.feeder.push(batch, camera if isinstance(camera, str) else "?", arrival)
        if why is not None:
            c[f"batches_{why}"] += 1
            c["measurements_dropped"] += m
            return False
        c["batches_accepted"] += 1
        return True

    def cycle(self, now: float, on_frame: Callable[[TrackTable], None] | None = None) -> TrackTable:
        """Process the batches complete at site clock ``now``; return the track set.
        ``on_frame`` is given the track set at each frame end before the last, when batches of
        several frames were ready at once."""
        now = float(now)
        if not math.isfinite(now):
            raise FusionInputError(f"now must be finite, got {now}")
        self.counters["cycles"] += 1
        self._refine_past(self.feeder.take_late())
        ready, cutoff = self.feeder.ready(now)
        if not ready:
            closed = self._close_frame(cutoff)
            self._table = self._make_table() if closed else self._table.without_past()
            return self._table
        frame_s, slot_s = self.params.frame_s, self.params.time_slot_s
        first = 0
        for k in range(len(ready) + 1):
            if k < len(ready) and self._frame is None:
                self._frame = self._open_frame(ready[k].t)
            frame = self._frame
            assert frame is not None
            new_frame = k < len(ready) and ready[k].t >= frame.start + frame_s - 1e-9
            if k > first and (k == len(ready) or new_frame or ready[k].t - ready[first].t > slot_s):
                self._process(ready[first:k], frame)
                first = k
            if new_frame:
                self._end_frame(frame)
                self._frame = self._open_frame(ready[k].t)
                if on_frame is not None and k > 0:  # a frame of this cycle's batches ended
                    on_frame(self._make_table())
        self._close_frame(cutoff)
        self._table = self._make_table()
        return self._table

    def due(self, now: float) -> float:
        """Site-clock time by which ``cycle`` should run again even if no batch comes."""
        due = self.feeder.due(now)
        if self._frame is not None:
            due = min(due, self._frame.start + self.params.frame_s + self.params.feeder.max_wait_s)
        return due

    def _refine_past(self, late: list[Batch]) -> None:
        """Late batches into the tracks' history samples of their capture times (late.py)."""
        if not late:
            return
        slots = self.bank.slots()
        used = 0
        for b in late:
            used += refine_history(self.store.hist, slots, b.t, b.xy, self.params.gate,
                                   0.5 * self.params.frame_s, b.cov)
        self.counters["batches_to_history"] += len(late)
        self.counters["measurements_to_history"] += used

    def _open_frame(self, start: float) -> _Frame:
        return _Frame(start, np.full(self.bank.capacity, -np.inf))

    def _close_frame(self, cutoff: float) -> bool:
        """End the open frame once no batch of it can still come, or at every cycle when
        cycles are a frame or more apart."""
        frame_s = self.params.frame_s
        slow = math.isfinite(self._last_cutoff) and cutoff - self._last_cutoff >= frame_s - 1e-9
        self._last_cutoff = max(self._last_cutoff, cutoff)
        f = self._frame
        if f is None or not (slow or cutoff >= f.start + frame_s - 1e-9):
            return False
        self._end_frame(f)
        self._frame = None
        return True

    def _process(self, group: list[Batch], frame: _Frame) -> None:
        """Batches within time_slot_s: predict (eq. 19), associate each, update (eq. 20)."""
        c = self.counters
        for b in group:
            if b.t < self.horizon:
                c["batches_out_of_order"] += 1
            self.horizon = max(self.horizon, b.t)
        c["batches_processed"] += len(group)
        store, bank = self.store, self.bank
        slots = self.predictor(bank, group[-1].t)
        if slots.shape[0] == 0:
            frame.left.extend(b for b in group if b.xy.shape[0])
            return
        mean, cov, vel = bank.mean[slots], bank.cov[slots], bank.vel[slots]
        belief = self.associator.belief(store.friendly, slots)
        for b in group:
            if b.xy.shape[0] == 0:
                continue
            lag = b.t - bank.time[slots] if bank.dim == 4 else np.zeros(slots.shape[0])
            assign = self.associator(b.xy, b.marker, mean, vel, cov, lag, belief, b.cov)
            hidden_hits = self.updater.add(store, b, assign, slots, lag, frame.lml)
            c["measurements_associated"] += int(np.count_nonzero(assign >= 0)) - hidden_hits
            c["measurements_explained"] += hidden_hits
            if self.occlusion is not None:
                pred = mean + vel * lag[:, None] if bank.dim == 4 else mean
                behind = self.occlusion.hidden(b.camera, b.bbox, b.xy, assign, slots.shape[0], pred)
                k = np.flatnonzero(behind >= 0)
                if k.shape[0]:
                    op = self.occlusion.params
                    k = k[self.updater.hold(store, slots[k], b.t, op.hold_s, op.min_age_s, frame.lml)]
                    assert b.bbox is not None
                    self.occlusion.constrain(bank, slots[k], b.camera, b.bbox[behind[k]], lag[k])
                    c["tracks_held"] += k.shape[0]
            miss = assign < 0
            if np.any(miss):
                frame.left.append(Batch(b.camera, b.seq, b.t, b.xy[miss], b.marker[miss],
                                        None if b.hidden is None else b.hidden[miss], b.epoch,
                                        None if b.cov is None else b.cov[miss],
                                        None if b.bbox is None else b.bbox[miss]))
        self.updater.apply(store, frame.lml)

    def _end_frame(self, frame: _Frame) -> None:
        """The end of a paper frame: judge the tracks, sample them, start new ones."""
        n_before = self.bank.slots().shape[0]
        if n_before:
            alive, merged, stitched = self.deleter(self.store, frame.lml)
            self.counters["tracks_deleted"] += n_before - alive.shape[0]
            self.counters["tracks_merged"] += merged
            self.counters["tracks_stitched"] += stitched
            self.store.sample(alive)
        self._initiate(frame.left)

    def _initiate(self, left: list[Batch]) -> None:
        if left:
            xy = np.concatenate([b.xy for b in left])
            t = np.concatenate([np.full(b.xy.shape[0], b.t) for b in left])
            mk = np.concatenate([b.marker for b in left])
            if any(b.hidden is not None for b in left):
                hid = np.concatenate([np.zeros(b.xy.shape[0], bool) if b.hidden is None
                                      else b.hidden for b in left])
                hp = self.params.hidden
                keep = unexplained(xy, hid, self.bank.mean[self.bank.slots()], hp.explain_m,
                                   hp.start_tracks)
                self.counters["measurements_explained"] += int(np.count_nonzero(~keep))
                xy, t, mk = xy[keep], t[keep], mk[keep]
        else:
            xy, t, mk = np.zeros((0, 2)), np.zeros(0), np.zeros(0)
        births = self.initiator.step(xy, t, mk)
        k = len(births)
        if k == 0:
            return
        room = max(self.params.max_tracks - self.bank.n_active, 0)
        if k > room:
            self.counters["births_dropped"] += k - room
            k = room
            if k == 0:
                return
        p = self.params
        self.store.add_births(births, k, p.gate.sigma, p.initiation.speed_sigma_mps,
                              p.deletion.confirm_hits, p.deletion.stitch_birth_m)
        self.counters["tracks_started"] += k

    def _make_table(self) -> TrackTable:
        return self.store.table(self.horizon)

    def table(self) -> TrackTable:
        """The track set of the last cycle."""
        return self._table

    def particles(self, track_id: int) -> np.ndarray:
        """(P, 2) particle positions of one track (float64 copy)."""
        return self.bank.state[self.store.slot(track_id), :, :2].astype(np.float64)

    def history(self, track_id: int, n: int | None = None) -> np.ndarray:
        """The last ``n`` per-frame samples of one track, oldest first: (n, 4) t, x, y, spread
        (at most ``history_length``)."""
        return self.store.hist.get(self.store.slot(track_id), n)

    @property
    def n_pending(self) -> int:
        return len(self.feeder.pending)

    @property
    def next_id(self) -> int:
        """The id the next new track gets."""
        return self.store.next_id

    def resume_ids(self, first: int) -> None:
        """New tracks get ids from ``first`` on (a restart continues above the ids it used)."""
        self.store.resume_ids(first)


__all__ = ["Batch", "TrackTable", "Tracker", "TrackerParams", "UnknownTrackError"]
