"""The multi-camera particle-filter tracker: bank, association, initiation, deletion composed.

Usage (pure, no I/O)::

    tracker = Tracker(TrackerParams())
    tracker.push("cam0", seq, t_capture, xy, marker)   # any order, any time; False = dropped
    table = tracker.cycle(now)                          # once per fixed cycle

Time. Batches (one camera frame each) carry their capture time ``t``. ``push`` buffers them and
rejects (returning False and counting) duplicates (same camera and seq), batches older than
``max_batch_age_s`` behind the newest capture time seen, batches more than ``max_future_s``
ahead of the last ``now`` given to ``cycle``, and malformed ones (shapes, NaN, inf).
``cycle(now)`` processes, in capture-time order, the buffered batches with t <= now −
``reorder_window_s`` (newer ones wait for the next cycle, so batches that arrive a little late
and out of order are still processed in order). For each batch every filter is predicted by its
own dt to the batch time; a batch older than a filter (it arrived after the reorder window) is
applied without predicting backwards: its measurements are compared with the particles moved
back by velocity × lag (constant velocity) or with the particles as they are (random walk), and
the batch is counted as out of order. Clock skew between hosts enters as such a small lag.

Time slots. The ready batches of a cycle are grouped into slots of at most ``time_slot_s`` of
capture time (0: one slot per distinct capture time, i.e. per batch). Per slot: predict every
filter once to the slot's newest batch time (the bank's kernels keep each filter's moments
current in the same pass); per batch associate (association.associate, one distance matrix)
against those moments moved by velocity × lag (lag <= 0, the batch's time minus the
filter's); then weight (eq. 20) each filter by all the slot's measurements in time order, and
resample each updated filter once (fused with its last weighting, bank.update). At 32
cameras × 15 fps this predicts and resamples once per cycle instead of once per camera frame.
A blob whose feet its camera could not see (``foot_hidden``, edge/occluders.py) that gates to
a track is presence, not a position (``_consume_hidden``).

Frames. The paper's "frame" (for τ, K-of-N and confirmation) is ``frame_s`` of capture time,
however often the tracker cycles. Per frame: confirmation, deletion by the τ-majority rule
and duplicate suppression (deletion.py), then initiation from the leftovers of all cameras
(initiation.py), then one history sample per track. A track born from an initiation cluster
keeps the cluster's points as its history before its first sample, and the first table in
which it is reported hands them on once (``TrackTable.past``, fusion/past.py).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from darkpath.fusion import kernels
from darkpath.fusion.association import GateParams, associate
from darkpath.fusion.bank import CONSTANT_VELOCITY, MOTION_MODELS, ParticleBank, spread_of
from darkpath.fusion.deletion import DeletionParams, MissWindow, duplicate_of_older, majority_below
from darkpath.fusion.errors import FusionInputError
from darkpath.fusion.friendly import FriendlyEvidence
from darkpath.fusion.history import HistoryRing
from darkpath.fusion.initiation import Births, InitiationParams, Initiator, shrink_velocity
from darkpath.fusion.past import PastLedger

TENTATIVE = 0
CONFIRMED = 1

COUNTERS = (
    "batches_in",
    "batches_accepted",
    "batches_duplicate",
    "batches_late",
    "batches_future",
    "batches_malformed",
    "batches_overflow",
    "batches_processed",
    "batches_out_of_order",
    "measurements_in",
    "measurements_dropped",
    "measurements_associated",
    "measurements_explained",
    "tracks_started",
    "tracks_deleted",
    "tracks_merged",
    "births_dropped",
    "cycles",
)


@dataclass(frozen=True)
class TrackerParams:
    """Every number of the tracker. Frame counts refer to tracker cycles that saw data."""

    n_particles: int = 500
    motion_model: str = CONSTANT_VELOCITY
    # constant velocity: acceleration spectral density q, m²/s³; random walk: m/√s
    process_noise: float = 0.3
    manoeuvre_fraction: float = 0.05  # of the particles, with manoeuvre_scale × noise std
    manoeuvre_scale: float = 3.0
    measurement_sigma: float = 0.15  # σ_m of eq. 20, metres
    gate_sigmas: float = 1.5
    gate_floor_m: float = 1.25
    assignment: str = "optimal"  # or "greedy" (association.py)
    # the friendly marker in the association (association.py, friendly.marker_penalty)
    marker_weight_m: float = 1.0  # metres per nat; 0: the paper's association
    marker_miss: float = 0.05
    marker_false: float = 0.1
    marker_min_marked: float = 1.0  # faded marked count before a track is believed friendly
    init_radius_m: float = 0.5
    init_max_speed_mps: float = 2.5
    init_window: int = 3  # N frames
    init_hits: int = 2  # K of them
    init_min_span_s: float = 0.3  # and spanning at least this long
    init_speed_sigma_mps: float = 1.0  # prior per-axis walking velocity spread
    confirm_hits: int = 2
    deletion_tau: int = 10
    tentative_tau: int = 4
    log_lik_threshold: float = -4.0
    merge_distance_m: float = 0.25
    merge_speed_mps: float = 0.5
    merge_frames: int = 5
    report_coast_s: float = 0.25  # a confirmed track unseen for longer is "coasting"
    # a measurement flagged foot-hidden (edge/occluders.py) weights its filter with this σ;
    # 0: it only counts as presence (Tracker._consume_hidden)
    hidden_sigma_m: float = 0.0
    # a foot-hidden leftover this near a filter or a seen leftover starts no track
    # (Tracker._unexplained); 0: every leftover may start one
    hidden_explain_m: float = 2.0
    max_batch_age_s: float = 2.0
    max_future_s: float = 10.0
    reorder_window_s: float = 0.02
    frame_s: float = 1.0 / 15.0  # a "frame" of the paper: the cameras' frame period
    time_slot_s: float = 0.034  # batches this close in capture time share one predict
    friendly_rate: float = 0.05
    history_length: int = 256
    resample_ess_fraction: float = 1.0
    max_tracks: int = 2000
    max_pending: int = 10000
    seed: int | None = 0
    dtype: str = "float32"

    def __post_init__(self) -> None:
        def need(ok: bool, name: str, rule: str) -> None:
            if not ok:
                raise FusionInputError(
                    f"TrackerParams.{name} must be {rule}, got {getattr(self, name)!r}"
                )

        need(self.n_particles >= 1, "n_particles", ">= 1")
        need(self.motion_model in MOTION_MODELS, "motion_model", f"one of {MOTION_MODELS}")
        for name in ("process_noise", "measurement_sigma", "gate_sigmas"):
            need(math.isfinite(getattr(self, name)) and getattr(self, name) > 0, name, "> 0")
        for name in ("gate_floor_m", "report_coast_s", "hidden_sigma_m", "hidden_explain_m",
                     "max_batch_age_s", "max_future_s", "reorder_window_s", "time_slot_s", "frame_s"):
            need(getattr(self, name) >= 0, name, ">= 0")
        need(0 <= self.friendly_rate <= 1, "friendly_rate", "in [0, 1]")
        need(math.isfinite(self.marker_min_marked) and self.marker_min_marked > 0,
             "marker_min_marked", "> 0")
        need(0 < self.resample_ess_fraction <= 1, "resample_ess_fraction", "in (0, 1]")
        need(self.history_length >= 1, "history_length", ">= 1")
        need(self.max_tracks >= 1, "max_tracks", ">= 1")
        need(self.max_pending >= 1, "max_pending", ">= 1")
        need(self.dtype in ("float32", "float64"), "dtype", "'float32' or 'float64'")
        need(self.init_speed_sigma_mps > 0, "init_speed_sigma_mps", "> 0")
        need(0 <= self.manoeuvre_fraction <= 1, "manoeuvre_fraction", "in [0, 1]")
        need(self.manoeuvre_scale >= 1, "manoeuvre_scale", ">= 1")
        self.gate()
        self.initiation()
        self.deletion()

    def gate(self) -> GateParams:
        return GateParams(
            self.measurement_sigma, self.gate_sigmas, self.gate_floor_m, self.assignment,
            self.marker_weight_m, self.marker_miss, self.marker_false,
        )

    def initiation(self) -> InitiationParams:
        return InitiationParams(
            self.init_radius_m, self.init_max_speed_mps, self.init_window, self.init_hits,
            self.init_min_span_s, measurement_sigma=self.measurement_sigma,
            speed_sigma_mps=self.init_speed_sigma_mps,
        )

    def deletion(self) -> DeletionParams:
        return DeletionParams(
            self.deletion_tau, self.tentative_tau, self.log_lik_threshold, self.confirm_hits,
            self.merge_distance_m, self.merge_speed_mps, self.merge_frames,
        )


@dataclass(frozen=True)
class Batch:
    """One camera frame's measurements as the tracker buffers them."""

    camera: str
    seq: int
    t: float
    xy: np.ndarray  # (M, 2) ground metres
    marker: np.ndarray  # (M,) friendly marker score in [0, 1]
    hidden: np.ndarray | None = None  # (M,) bool: foot hidden (edge/occluders.py); None: none


@dataclass
class TrackTable:
    """The track set after a cycle, one row per track, ordered by id."""

    time: float  # capture time of the newest batch processed so far
    ids: np.ndarray  # (K,) int64, stable, never reused
    status: np.ndarray  # (K,) uint8: 0 tentative, 1 confirmed
    mean: np.ndarray  # (K, 2) metres, at time t
    cov: np.ndarray  # (K, 2, 2)
    spread: np.ndarray  # (K,) particle std, sqrt(trace(cov)/2)
    velocity: np.ndarray  # (K, 2) m/s
    t: np.ndarray  # (K,) time each filter's state refers to
    age: np.ndarray  # (K,) seconds since the track started
    hits: np.ndarray  # (K,) frames with an associated measurement
    last_update: np.ndarray  # (K,) capture time of the last associated measurement
    friendly: np.ndarray  # (K,) marker evidence in [0, 1]
    coasting: np.ndarray  # (K,) bool: unseen for more than report_coast_s
    # (n, 4) t, track_id, x, y: samples from before confirmation of the tracks reported for
    # the first time in this table (their cluster points, tentative samples); once per track
    past: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def reported(self) -> np.ndarray:
        """(K,) bool: tracks to record and score: confirmed and not coasting."""
        return (self.status == CONFIRMED) & ~self.coasting

    def rows(self) -> np.ndarray:
        """(n, 4) t, track_id, x, y of the reported tracks (the tracks-CSV columns)."""
        r = self.reported()
        return np.column_stack([self.t[r], self.ids[r].astype(np.float64), self.mean[r]])

    def rows_with_past(self) -> np.ndarray:
        """(n, 4) what a recorder writes: the past rows, then rows(). Over a run, each
        track's past comes before its first reported row and is never repeated."""
        return np.concatenate([self.past, self.rows()])

    def without_past(self) -> TrackTable:
        """The same table with no past rows (handed on already)."""
        return replace(self, past=np.zeros((0, 4))) if self.past.shape[0] else self

    @classmethod
    def empty(cls, time: float = -math.inf) -> TrackTable:
        z = np.zeros
        return cls(time, z(0, dtype=np.int64), z(0, dtype=np.uint8), z((0, 2)), z((0, 2, 2)),
                   z(0), z((0, 2)), z(0), z(0), z(0, dtype=np.int64), z(0), z(0),
                   z(0, dtype=bool), z((0, 4)))


class UnknownTrackError(KeyError):
    """No active track has this id."""


class Tracker:
    """Online multi-target tracker; see the module docstring for the time model."""

    def __init__(self, params: TrackerParams | None = None) -> None:
        self.params = p = params or TrackerParams()
        kernels.warm_up(np.dtype(p.dtype))
        self.bank = ParticleBank(
            p.n_particles, p.motion_model, 16, np.dtype(p.dtype).type,
            p.manoeuvre_fraction, p.manoeuvre_scale, seed=p.seed,
        )
        cap = self.bank.capacity
        self._gate = p.gate()
        self._del = p.deletion()
        self.initiator = Initiator(p.initiation())
        self.misses = MissWindow(p.deletion_tau, cap, p.tentative_tau)
        self.hist = HistoryRing(p.history_length, cap)
        self.past = PastLedger(cap)
        self.friendly = FriendlyEvidence(p.friendly_rate, cap)
        self.ids = np.full(cap, -1, dtype=np.int64)
        self.status = np.zeros(cap, dtype=np.uint8)
        self.hits = np.zeros(cap, dtype=np.int64)
        self.created = np.zeros(cap)
        self.last_update = np.zeros(cap)
        self.dup_count = np.zeros(cap, dtype=np.int64)
        # reported velocity: the bank's for constant velocity; for the random walk (no
        # velocity state) a smoothed finite difference of the mean, one step per frame
        self.vel = self.bank.vel if self.bank.dim == 4 else np.zeros((cap, 2))
        self._prev_mean = np.zeros((cap, 2))
        self._mean_t = np.zeros(cap)
        self._slot_of: dict[int, int] = {}
        self._next_id = 1
        self._pending: list[Batch] = []
        # the paper's frame (for tau, K-of-N, confirmation): frame_s of capture time, however
        # often the tracker cycles; per-filter best log-likelihood and leftovers accumulate
        self._frame_lml: np.ndarray | None = None
        self._frame_start = -math.inf
        self._last_cutoff = -math.inf
        self._left: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]] = []
        self._seen: dict[str, tuple[deque[int], set[int]]] = {}
        self.newest_t = -math.inf
        self.horizon = -math.inf
        self._now = -math.inf
        self.counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self._table = TrackTable.empty()

    # ---- input -----------------------------------------------------------------------------

    def push(
        self,
        camera: str,
        seq: int,
        t: float,
        xy: np.ndarray,
        marker: np.ndarray | None = None,
        foot_hidden: np.ndarray | None = None,
    ) -> bool:
        """Buffer one camera frame: ``xy`` (M, 2) ground metres, ``marker`` (M,) scores in
        [0, 1] (None: zeros), ``foot_hidden`` (M,) bool (None: none hidden). Returns False (and
        counts why) when the batch is dropped."""
        c = self.counters
        p = self.params
        c["batches_in"] += 1
        parsed = _parse_batch(camera, seq, t, xy, marker, foot_hidden)
        if isinstance(parsed, int):
            c["batches_malformed"] += 1
            c["measurements_dropped"] += parsed
            return False
        m = parsed.xy.shape[0]
        c["measurements_in"] += m
        reason = None
        seen = self._seen.get(parsed.camera)
        if seen is not None and parsed.seq in seen[1]:
            reason = "batches_duplicate"
        elif parsed.t < self.newest_t - p.max_batch_age_s:
            reason = "batches_late"
        elif math.isfinite(self._now) and parsed.t > self._now + p.max_future_s:
            reason = "batches_future"
        elif len(self._pending) >= p.max_pending:
            reason = "batches_overflow"
        if reason is not None:
            c[reason] += 1
            c["measurements_dropped"] += m
            return False
        if seen is None:
            seen = self._seen[parsed.camera] = (deque(), set())
        order, members = seen
        order.append(parsed.seq)
        members.add(parsed.seq)
        if len(order) > 4096:
            members.discard(order.popleft())
        self.newest_t = max(self.newest_t, parsed.t)
        self._pending.append(parsed)
        c["batches_accepted"] += 1
        return True

    # ---- the cycle -------------------------------------------------------------------------

    def cycle(self, now: float) -> TrackTable:
        """Process the buffered batches up to now − reorder_window_s; return the track set."""
        now = float(now)
        if not math.isfinite(now):
            raise FusionInputError(f"now must be finite, got {now}")
        self._now = max(self._now, now)
        self.counters["cycles"] += 1
        cutoff = now - self.params.reorder_window_s
        ready = [b for b in self._pending if b.t <= cutoff]
        if not ready:
            if self._close_frame(cutoff):
                self._table = self._make_table()
            else:
                self._table = self._table.without_past()
            return self._table
        self._pending = [b for b in self._pending if b.t > cutoff]
        ready.sort(key=lambda b: (b.t, b.camera, b.seq))
        frame_s = self.params.frame_s
        first = 0
        for k in range(len(ready) + 1):
            if k < len(ready) and self._frame_lml is None:
                self._frame_lml = np.full(self.bank.capacity, -np.inf)
                self._frame_start = ready[k].t
            new_frame = k < len(ready) and ready[k].t >= self._frame_start + frame_s - 1e-9
            end_slot = k == len(ready) or new_frame or ready[k].t - ready[first].t > self.params.time_slot_s
            if k > first and end_slot:
                assert self._frame_lml is not None
                self._process_slot(ready[first:k], self._frame_lml, self._left)
                first = k
            if new_frame:
                assert self._frame_lml is not None
                self._end_frame(self._frame_lml, self._left)
                self._frame_lml = np.full(self.bank.capacity, -np.inf)
                self._left = []
                self._frame_start = ready[k].t
        self._close_frame(cutoff)
        self._table = self._make_table()
        return self._table

    def _close_frame(self, cutoff: float) -> bool:
        """End the open frame once no batch of it can still come (batches wait at most
        reorder_window_s), or at every cycle when cycles are a frame or more apart."""
        frame_s = self.params.frame_s
        slow = cutoff - self._last_cutoff >= frame_s - 1e-9
        self._last_cutoff = max(self._last_cutoff, cutoff)
        if self._frame_lml is None or not (slow or cutoff >= self._frame_start + frame_s - 1e-9):
            return False
        self._end_frame(self._frame_lml, self._left)
        self._frame_lml, self._left = None, []
        return True

    def _process_slot(
        self,
        group: list[Batch],
        frame_lml: np.ndarray,
        left: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]],
    ) -> None:
        """One time slot of batches (sorted, within time_slot_s of capture time): predict
        every filter once to the newest batch time, take the moments once, associate each
        batch against them (older batches through velocity × lag), weight the filters by all
        the slot's measurements in time order, resample the updated filters once."""
        p = self.params
        c = self.counters
        bank = self.bank
        for b in group:
            if b.t < self.horizon:
                c["batches_out_of_order"] += 1
            self.horizon = max(self.horizon, b.t)
        c["batches_processed"] += len(group)
        slots = bank.slots()
        if slots.shape[0] == 0:
            for b in group:
                if b.xy.shape[0]:
                    left.append((b.xy, np.full(b.xy.shape[0], b.t), b.marker, b.hidden))
            return
        bank._predict(slots, np.maximum(group[-1].t - bank.time[slots], 0.0), p.process_noise)
        mean, cov, vel = bank.mean[slots], bank.cov[slots], bank.vel[slots]
        belief = self.friendly.belief(slots, p.marker_min_marked) if p.marker_weight_m > 0 else None
        filters: list[np.ndarray] = []
        zs: list[np.ndarray] = []
        lags: list[np.ndarray] = []
        for b in group:
            m = b.xy.shape[0]
            if m == 0:
                continue
            lag = np.minimum(b.t - bank.time[slots], 0.0)
            shifted = mean + vel * lag[:, None] if bank.dim == 4 and lag.min() < 0 else mean
            assign = associate(b.xy, shifted, cov, self._gate, b.marker, belief)
            hit = gated = assign >= 0
            if b.hidden is not None and np.any(hit & b.hidden):
                hit = self._consume_hidden(b, assign, hit, slots, lag, frame_lml)
            n_hit = int(np.count_nonzero(hit))
            if n_hit:
                a = assign[hit]
                fs = slots[a]
                filters.append(fs)
                zs.append(b.xy[hit])
                lags.append(lag[a])
                self.last_update[fs] = np.maximum(self.last_update[fs], b.t)
                self.friendly.update(fs, b.marker[hit])
                c["measurements_associated"] += n_hit
            miss = ~gated
            if np.any(miss):
                left.append((b.xy[miss], np.full(int(np.count_nonzero(miss)), b.t), b.marker[miss],
                             None if b.hidden is None else b.hidden[miss]))
        if filters:
            fs = np.concatenate(filters)
            lml = bank._update(fs, np.concatenate(zs), p.measurement_sigma, np.concatenate(lags),
                               True, p.resample_ess_fraction)
            np.maximum.at(frame_lml, fs, lml)

    def _smooth_velocity(self, slots: np.ndarray) -> None:
        """Random walk only: one smoothing step of the reported velocity from the change of
        the mean since the last frame."""
        mean = self.bank.mean[slots]
        dt = self.bank.time[slots] - self._mean_t[slots]
        ok = dt > 1e-6
        v = self.vel[slots]
        inst = (mean[ok] - self._prev_mean[slots][ok]) / dt[ok, None]
        v[ok] = 0.7 * v[ok] + 0.3 * inst
        self.vel[slots] = v
        self._prev_mean[slots] = mean
        self._mean_t[slots] = self.bank.time[slots]

    def _end_frame(
        self,
        frame_lml: np.ndarray,
        left: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]],
    ) -> None:
        slots = self.bank.slots()
        if slots.shape[0]:
            lml = frame_lml[slots]
            self.misses.push(slots, lml < self._del.log_lik_threshold)
            seen = np.isfinite(lml)
            self.hits[slots[seen]] += 1
            promote = (self.status[slots] == TENTATIVE) & (self.hits[slots] >= self._del.confirm_hits)
            self.status[slots[promote]] = CONFIRMED
            if self.bank.dim == 2:
                self._smooth_velocity(slots)
            dup = duplicate_of_older(self.bank.mean[slots], self.vel[slots], self.ids[slots],
                                     self._del)
            self.dup_count[slots] = np.where(dup, self.dup_count[slots] + 1, 0)
            merged = self.dup_count[slots] >= self._del.merge_frames
            stale = majority_below(
                self.misses, slots, self.status[slots] == TENTATIVE, self._del
            )
            kill = merged | stale
            if np.any(kill):
                self._delete(slots[kill])
                self.counters["tracks_merged"] += int(np.count_nonzero(merged))
            alive = slots[~kill]
            self.hist.push(alive, self.bank.time[alive], self.bank.mean[alive],
                           spread_of(self.bank.cov[alive]))
        if left:
            xy = np.concatenate([a for a, _, _, _ in left])
            t = np.concatenate([b for _, b, _, _ in left])
            mk = np.concatenate([m for _, _, m, _ in left])
            if any(h is not None for _, _, _, h in left):
                hid = np.concatenate([np.zeros(a.shape[0], bool) if h is None else h
                                      for a, _, _, h in left])
                keep = self._unexplained(xy, hid)
                xy, t, mk = xy[keep], t[keep], mk[keep]
        else:
            xy, t, mk = np.zeros((0, 2)), np.zeros(0), np.zeros(0)
        births = self.initiator.step(xy, t, mk)
        if len(births):
            self._start(births)

    def _consume_hidden(self, b: Batch, assign: np.ndarray, hit: np.ndarray, slots: np.ndarray,
                        lag: np.ndarray, frame_lml: np.ndarray) -> np.ndarray:
        """Measurements whose feet the camera could not see (over a box, below the frame) are
        a person's presence but only a guess of his position: gated to a filter, one is
        explained by it (not left for initiation) and counts as a detection for the τ rule
        and for coasting, and weights it only with ``hidden_sigma_m`` (0: not at all), so it
        cannot drag a filter that another camera sees away from that camera's measurement.
        Returns the hits that weight their filter with the usual σ."""
        assert b.hidden is not None
        p = self.params
        hid = hit & b.hidden
        a = assign[hid]
        fs = slots[a]
        self.last_update[fs] = np.maximum(self.last_update[fs], b.t)
        self.friendly.update(fs, b.marker[hid])
        if p.hidden_sigma_m > 0:
            lml = self.bank.update(fs, b.xy[hid], p.hidden_sigma_m, lag[a], resample=True,
                                   ess_fraction=p.resample_ess_fraction)
            np.maximum.at(frame_lml, fs, np.maximum(lml, self._del.log_lik_threshold))
        else:
            np.maximum.at(frame_lml, fs, self._del.log_lik_threshold)
        self.counters["measurements_explained"] += int(fs.shape[0])
        return hit & ~b.hidden

    def _unexplained(self, xy: np.ndarray, hidden: np.ndarray) -> np.ndarray:
        """Which leftovers go on to initiation. A foot-hidden one's ground point is a guess
        along the camera ray (on rendered arena video: median error 0.6 m, 90th percentile
        1.4 m, past the gate), so within ``hidden_explain_m`` of a filter or of a seen leftover
        of the same frame it is that person seen badly, not a new one; kept, it would start
        a ghost track beside him that only such guesses feed. Farther from everyone it is
        kept: a person entering with his feet cut by the image border must still start one."""
        keep = ~hidden
        r = self.params.hidden_explain_m
        if r <= 0 or keep.all():
            return np.ones(hidden.shape[0], dtype=bool)
        cand = np.flatnonzero(hidden)
        others = np.concatenate([self.bank.mean[self.bank.slots()].astype(np.float64), xy[keep]])
        if others.shape[0]:
            d2 = ((xy[cand, None, :] - others[None, :, :]) ** 2).sum(axis=2).min(axis=1)
            far = d2 > r * r
        else:
            far = np.ones(cand.shape[0], dtype=bool)
        keep[cand[far]] = True
        self.counters["measurements_explained"] += int(np.count_nonzero(~far))
        return keep

    def _delete(self, slots: np.ndarray) -> None:
        self.bank.remove(slots)
        for s in slots.tolist():
            self._slot_of.pop(int(self.ids[s]), None)
        self.ids[slots] = -1
        self.counters["tracks_deleted"] += int(slots.shape[0])

    def _sync_capacity(self) -> None:
        cap = self.bank.capacity
        old = self.ids.shape[0]
        if cap == old:
            return
        extra = cap - old
        self.ids = np.concatenate([self.ids, np.full(extra, -1, dtype=np.int64)])
        names = ["status", "hits", "created", "last_update", "dup_count", "_prev_mean", "_mean_t"]
        if self.bank.dim == 4:
            self.vel = self.bank.vel  # the bank grew its own
        else:
            names.append("vel")
        for name in names:
            a = getattr(self, name)
            setattr(self, name, np.concatenate([a, np.zeros((extra, *a.shape[1:]), a.dtype)]))
        self.misses.grow(cap)
        self.hist.grow(cap)
        self.past.grow(cap)
        self.friendly.grow(cap)

    def _start(self, births: Births) -> None:
        p = self.params
        room = p.max_tracks - self.bank.n_active
        k = len(births)
        if k > room:
            self.counters["births_dropped"] += k - max(room, 0)
            k = max(room, 0)
            if k == 0:
                return
        v, vstd = shrink_velocity(
            births.velocity[:k], births.baseline_s[:k], p.measurement_sigma,
            p.init_speed_sigma_mps,
        )
        slots = self.bank.add(
            births.xy[:k], births.t[:k], pos_sigma=p.measurement_sigma, velocity=v,
            vel_sigma=vstd,
        )
        self._sync_capacity()
        ids = np.arange(self._next_id, self._next_id + k, dtype=np.int64)
        self._next_id += k
        self.ids[slots] = ids
        self._slot_of.update(zip(ids.tolist(), slots.tolist(), strict=True))
        self.hits[slots] = births.hits[:k]
        self.status[slots] = np.where(births.hits[:k] >= p.confirm_hits, CONFIRMED, TENTATIVE)
        self.created[slots] = births.t[:k]
        self.last_update[slots] = births.t[:k]
        self.dup_count[slots] = 0
        self.misses.reset(slots)
        self.hist.reset(slots)
        self.friendly.reset(slots, births.marker_sum[:k], births.marker_count[:k])
        if self.bank.dim == 2:
            self.vel[slots] = 0.0
            self._prev_mean[slots] = self.bank.mean[slots]
            self._mean_t[slots] = births.t[:k]
        self._start_history(slots, births, k)
        self.counters["tracks_started"] += k

    def _start_history(self, slots: np.ndarray, births: Births, k: int) -> None:
        """A new track's history: its cluster points earlier than its birth (spread σ_m),
        then its first filter sample."""
        self.past.reset(slots)
        if births.past_t is not None and births.past_xy is not None and births.past_n is not None:
            pt = births.past_t[:k]
            j = np.arange(pt.shape[1])
            with np.errstate(invalid="ignore"):
                earlier = (j[None, :] < births.past_n[:k, None]) & (pt < births.t[:k, None] - 1e-9)
            n = np.cumprod(earlier, axis=1).sum(axis=1)
            self.hist.extend(slots, pt, births.past_xy[:k], self.params.measurement_sigma, n)
        self.hist.push(slots, self.bank.time[slots], self.bank.mean[slots],
                       spread_of(self.bank.cov[slots]))

    def _make_table(self) -> TrackTable:
        slots = self.bank.slots()
        slots = slots[np.argsort(self.ids[slots], kind="stable")]
        cov = self.bank.cov[slots]  # fancy indexing: every column below is a copy
        last = self.last_update[slots]
        status = self.status[slots]
        coasting = (self.horizon - last) > self.params.report_coast_s
        return TrackTable(
            time=self.horizon,
            ids=self.ids[slots],
            status=status,
            mean=self.bank.mean[slots],
            cov=cov,
            spread=spread_of(cov),
            velocity=self.vel[slots],
            t=self.bank.time[slots],
            age=self.horizon - self.created[slots],
            hits=self.hits[slots],
            last_update=last,
            friendly=self.friendly.value(slots),
            coasting=coasting,
            past=self.past.collect(self.hist, slots, self.ids[slots], self.bank.time[slots],
                                   status == CONFIRMED, (status == CONFIRMED) & ~coasting),
        )

    # ---- queries ---------------------------------------------------------------------------

    def table(self) -> TrackTable:
        """The track set of the last cycle."""
        return self._table

    def _slot(self, track_id: int) -> int:
        try:
            return self._slot_of[int(track_id)]
        except KeyError:
            raise UnknownTrackError(f"no active track with id {track_id}") from None

    def particles(self, track_id: int) -> np.ndarray:
        """(P, 2) particle positions of one track (float64 copy)."""
        return self.bank.state[self._slot(track_id), :, :2].astype(np.float64)

    def history(self, track_id: int, n: int | None = None) -> np.ndarray:
        """The last ``n`` per-cycle samples of one track, oldest first: (n, 4) t, x, y, spread
        (at most ``history_length``)."""
        return self.hist.get(self._slot(track_id), n)

    @property
    def n_pending(self) -> int:
        return len(self._pending)

    @property
    def next_id(self) -> int:
        """The id the next new track gets."""
        return self._next_id

    def resume_ids(self, first: int) -> None:
        """New tracks get ids from ``first`` on (a restart continues above the ids it used)."""
        self._next_id = max(self._next_id, int(first))


def _parse_batch(
    camera: object, seq: object, t: object, xy: object, marker: object, hidden: object = None
) -> Batch | int:
    """A validated Batch, or the number of measurements (0 if unknown) of a malformed one."""
    try:
        arr = np.array(xy, dtype=np.float64)  # a copy: the caller may reuse its buffer
    except (TypeError, ValueError):
        return 0
    if arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        return 0
    m = int(arr.shape[0])
    if not isinstance(camera, str) or not camera:
        return m
    if isinstance(seq, bool) or not isinstance(seq, int | np.integer):
        return m
    try:
        tf = float(t)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return m
    if not math.isfinite(tf) or not np.isfinite(arr).all():
        return m
    if marker is None:
        mk = np.zeros(m)
    else:
        try:
            mk = np.array(marker, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            return m
        if mk.shape[0] != m:
            return m
        if m:
            lo, hi = float(mk.min()), float(mk.max())  # NaN or inf anywhere shows here
            if not (math.isfinite(lo) and math.isfinite(hi)):
                return m
            if lo < 0.0 or hi > 1.0:
                np.clip(mk, 0.0, 1.0, out=mk)
    hid = None
    if hidden is not None:
        try:
            hid = np.asarray(hidden).reshape(-1)
        except (TypeError, ValueError):
            return m
        if hid.shape[0] != m or hid.dtype.kind not in "bui":
            return m
        hid = hid.astype(bool)
        if not hid.any():
            hid = None
    return Batch(camera, int(seq), tf, arr, mk, hid)


__all__ = [
    "CONFIRMED",
    "TENTATIVE",
    "Batch",
    "TrackTable",
    "Tracker",
    "TrackerParams",
    "UnknownTrackError",
]
