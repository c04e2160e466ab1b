"""The track store: what the tracker keeps per track beside its particle filter.

One row per bank slot (``ParticleBank`` slot k is track row k): id, status, hit count, start
time, time of the last associated measurement, duplicate streak, and for the random walk
(no velocity state) the reported velocity; with the miss window of the τ rule, the history
ring, the past ledger and the friendly evidence. ``grow`` follows the bank's capacity for all
of them at once; ``table`` reads the rows out as a :class:`TrackTable`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from darkpath.fusion.bank import ParticleBank, spread_of
from darkpath.fusion.deletion import MissWindow
from darkpath.fusion.friendly import FriendlyEvidence
from darkpath.fusion.history import HistoryRing
from darkpath.fusion.initiation import Births, shrink_velocity
from darkpath.fusion.params import TrackerParams
from darkpath.fusion.past import PastLedger
from darkpath.schemas.tracks import TRACK_CONFIRMED, TRACK_FRESH_S


class UnknownTrackError(KeyError):
    """No active track has this id."""


@dataclass
class TrackTable:
    """The track set after a cycle, one row per track, ordered by id."""

    time: float  # capture time of the newest batch processed so far
    ids: np.ndarray  # (K,) int64, stable, never reused
    status: np.ndarray  # (K,) uint8: schemas.tracks TRACK_TENTATIVE / TRACK_CONFIRMED
    mean: np.ndarray  # (K, 2) metres, at time t
    cov: np.ndarray  # (K, 2, 2)
    spread: np.ndarray  # (K,) particle std, sqrt(trace(cov)/2)
    velocity: np.ndarray  # (K, 2) m/s
    t: np.ndarray  # (K,) time each filter's state refers to
    age: np.ndarray  # (K,) seconds since the track started
    hits: np.ndarray  # (K,) frames with an associated measurement
    last_update: np.ndarray  # (K,) capture time of the last associated measurement
    friendly: np.ndarray  # (K,) marker evidence in [0, 1]
    coasting: np.ndarray  # (K,) bool: unseen for more than TRACK_FRESH_S
    # (n, 4) t, track_id, x, y: samples from before confirmation of the tracks reported for
    # the first time in this table (their cluster points, tentative samples); once per track
    past: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def reported(self) -> np.ndarray:
        """(K,) bool: tracks to record and score: confirmed and not coasting."""
        return (self.status == TRACK_CONFIRMED) & ~self.coasting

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


_UNSET = ("ids", "parent")  # the columns whose empty rows hold -1


@dataclass
class _Rows:
    """The per-track columns (one row per slot); ``grow`` pads every field alike."""

    ids: np.ndarray
    status: np.ndarray
    hits: np.ndarray
    created: np.ndarray
    last_update: np.ndarray
    dup_count: np.ndarray
    parent: np.ndarray  # the confirmed track a filter was born beside (-1: none), deletion.py
    walk_velocity: np.ndarray  # random walk only: smoothed finite difference of the mean
    prev_mean: np.ndarray
    mean_t: np.ndarray

    @classmethod
    def zeros(cls, cap: int) -> _Rows:
        z = np.zeros
        return cls(np.full(cap, -1, dtype=np.int64), z(cap, dtype=np.uint8), z(cap, dtype=np.int64),
                   z(cap), z(cap), z(cap, dtype=np.int64), np.full(cap, -1, dtype=np.int64),
                   z((cap, 2)), z((cap, 2)), z(cap))

    def grow(self, cap: int) -> None:
        for f in fields(self):
            a = getattr(self, f.name)
            pad = np.full((cap - a.shape[0], *a.shape[1:]), -1 if f.name in _UNSET else 0, a.dtype)
            setattr(self, f.name, np.concatenate([a, pad]))


class TrackStore:
    """Per-track state beside the bank's filters, and the id <-> slot map."""

    def __init__(self, bank: ParticleBank, params: TrackerParams) -> None:
        cap = bank.capacity
        self.bank = bank
        self.rows = _Rows.zeros(cap)
        self.misses = MissWindow(params.deletion.tau, cap, params.deletion.tentative_tau)
        self.hist = HistoryRing(params.history_length, cap)
        self.past = PastLedger(cap)
        self.friendly = FriendlyEvidence(params.marker.rate, cap)
        self._slot_of: dict[int, int] = {}
        self._next_id = 1

    @property
    def next_id(self) -> int:
        return self._next_id

    def resume_ids(self, first: int) -> None:
        """New tracks get ids from ``first`` on (a restart continues above the ids it used)."""
        self._next_id = max(self._next_id, int(first))

    def velocity(self, slots: np.ndarray) -> np.ndarray:
        """(k, 2) reported velocity: the bank's for constant velocity, else the smoothed one."""
        return self.bank.vel[slots] if self.bank.dim == 4 else self.rows.walk_velocity[slots]

    def grow(self) -> None:
        """Follow the bank's capacity (after it added filters)."""
        cap = self.bank.capacity
        if cap == self.rows.ids.shape[0]:
            return
        self.rows.grow(cap)
        for part in (self.misses, self.hist, self.past, self.friendly):
            part.grow(cap)

    def start(self, slots: np.ndarray, t: np.ndarray, hits: np.ndarray, confirmed: np.ndarray,
              marker_sum: np.ndarray, marker_count: np.ndarray) -> np.ndarray:
        """New tracks in ``slots`` (filters just added); returns their ids."""
        self.grow()
        k = slots.shape[0]
        ids = np.arange(self._next_id, self._next_id + k, dtype=np.int64)
        self._next_id += k
        r = self.rows
        r.ids[slots] = ids
        self._slot_of.update(zip(ids.tolist(), slots.tolist(), strict=True))
        r.hits[slots] = hits
        r.status[slots] = np.where(confirmed, TRACK_CONFIRMED, 0)
        r.created[slots] = t
        r.last_update[slots] = t
        r.dup_count[slots] = 0
        r.parent[slots] = -1
        r.walk_velocity[slots] = 0.0
        r.prev_mean[slots] = self.bank.mean[slots]
        r.mean_t[slots] = t
        self.misses.reset(slots)
        self.hist.reset(slots)
        self.past.reset(slots)
        self.friendly.reset(slots, marker_sum, marker_count)
        return ids

    def add_births(self, births: Births, k: int, sigma: float, speed_sigma_mps: float,
                   confirm_hits: int, parent_m: float = 0.0) -> np.ndarray:
        """Start filters and tracks for the first ``k`` births (positions spread σ_m,
        velocities shrunk toward the walking prior; confirmed at once with ``confirm_hits``
        hits as candidates); their history is the cluster points from before the birth, then
        the first filter sample. A birth within ``parent_m`` of a confirmed track has it as its
        parent (the nearest). Returns the slots."""
        parent = self._parents(births.xy[:k], parent_m)
        v, vstd = shrink_velocity(births.velocity[:k], births.baseline_s[:k], sigma, speed_sigma_mps)
        slots = self.bank.add(births.xy[:k], births.t[:k], pos_sigma=sigma, velocity=v, vel_sigma=vstd)
        self.start(slots, births.t[:k], births.hits[:k], births.hits[:k] >= confirm_hits,
                   births.marker_sum[:k], births.marker_count[:k])
        self.rows.parent[slots] = parent
        if births.past_t is not None and births.past_xy is not None and births.past_n is not None:
            pt = births.past_t[:k]
            j = np.arange(pt.shape[1])
            with np.errstate(invalid="ignore"):
                earlier = (j[None, :] < births.past_n[:k, None]) & (pt < births.t[:k, None] - 1e-9)
            n = np.cumprod(earlier, axis=1).sum(axis=1)
            self.hist.extend(slots, pt, births.past_xy[:k], sigma, n)
        self.sample(slots)
        return slots

    def _parents(self, xy: np.ndarray, within_m: float) -> np.ndarray:
        """(k,) id of the confirmed track nearest to each point within ``within_m``, else -1."""
        out = np.full(xy.shape[0], -1, dtype=np.int64)
        live = self.bank.slots()
        live = live[self.rows.status[live] == TRACK_CONFIRMED]
        if within_m <= 0 or live.shape[0] == 0 or xy.shape[0] == 0:
            return out
        d = np.hypot(*(xy[:, None, :] - self.bank.mean[live][None, :, :2]).transpose(2, 0, 1))
        j = d.argmin(axis=1)
        near = d[np.arange(xy.shape[0]), j] <= within_m
        out[near] = self.rows.ids[live[j[near]]]
        return out

    def inherit(self, heir: int, dying: int) -> None:
        """Slot ``heir`` goes on as the track in slot ``dying``, which is to be deleted next:
        its id, confirmation, start time and marker evidence (added to the heir's own)."""
        r = self.rows
        ids = int(r.ids[dying])
        self._slot_of.pop(int(r.ids[heir]), None)
        r.ids[heir], r.ids[dying] = ids, -1  # deleting the dying slot then unmaps nothing
        self._slot_of[ids] = int(heir)
        r.status[heir] = max(r.status[heir], r.status[dying])
        r.created[heir] = min(r.created[heir], r.created[dying])
        r.parent[heir] = -1
        self.friendly.alpha[heir] += self.friendly.alpha[dying]
        self.friendly.beta[heir] += self.friendly.beta[dying]

    def delete(self, slots: np.ndarray) -> None:
        self.bank.remove(slots)
        for s in slots.tolist():
            self._slot_of.pop(int(self.rows.ids[s]), None)
        self.rows.ids[slots] = -1

    def sample(self, slots: np.ndarray) -> None:
        """One history sample per track: its filter's time, mean and spread."""
        b = self.bank
        self.hist.push(slots, b.time[slots], b.mean[slots], spread_of(b.cov[slots]))

    def smooth_walk_velocity(self, slots: np.ndarray) -> None:
        """Random walk only: one smoothing step of the reported velocity from the change of
        the mean since the last frame."""
        r = self.rows
        mean = self.bank.mean[slots]
        dt = self.bank.time[slots] - r.mean_t[slots]
        ok = dt > 1e-6
        v = r.walk_velocity[slots]
        inst = (mean[ok] - r.prev_mean[slots][ok]) / dt[ok, None]
        v[ok] = 0.7 * v[ok] + 0.3 * inst
        r.walk_velocity[slots] = v
        r.prev_mean[slots] = mean
        r.mean_t[slots] = self.bank.time[slots]

    def slot(self, track_id: int) -> int:
        try:
            return self._slot_of[int(track_id)]
        except KeyError:
            raise UnknownTrackError(f"no active track with id {track_id}") from None

    def table(self, horizon: float) -> TrackTable:
        """Every track at ``horizon`` (the newest capture time processed), ordered by id."""
        b, r = self.bank, self.rows
        slots = b.slots()
        slots = slots[np.argsort(r.ids[slots], kind="stable")]
        cov = b.cov[slots]  # fancy indexing: every column below is a copy
        last = r.last_update[slots]
        status = r.status[slots]
        coasting = (horizon - last) > TRACK_FRESH_S
        confirmed = status == TRACK_CONFIRMED
        ids = r.ids[slots]
        return TrackTable(
            time=horizon, ids=ids, status=status, mean=b.mean[slots], cov=cov,
            spread=spread_of(cov), velocity=self.velocity(slots), t=b.time[slots],
            age=horizon - r.created[slots], hits=r.hits[slots], last_update=last,
            friendly=self.friendly.value(slots), coasting=coasting,
            past=self.past.collect(self.hist, slots, ids, b.time[slots], confirmed,
                                   confirmed & ~coasting),
        )
