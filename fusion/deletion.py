"""Track deletion, confirmation and duplicate suppression (paper section 4).

"A filter whose cumulative weight was below the threshold for a majority of the last τ frames
is deactivated." A frame is one tracker cycle that processed at least one camera frame; a
filter's cumulative weight in it is its best log marginal likelihood over that cycle's camera
frames (−inf when no measurement was associated), compared with ``log_lik_threshold``
(log of a density in 1/m²: eq. 20 with the 2-D normaliser 1/(2πσ_m²)). Tentative filters use the
shorter window ``tentative_tau``. A filter is confirmed after ``confirm_hits`` frames with an
associated measurement (hits made while it was a candidate count).

Duplicates: hard assignment keeps one measurement from feeding two filters, but with several
cameras two filters can each win some of one person's measurements. A filter that stays
within ``merge_distance_m`` of an older filter, moving at a velocity within
``merge_speed_mps`` of it, for ``merge_frames`` frames in a row is deleted (crossing people
differ in velocity, so they are kept apart).

Identity stitching: one person's blob split in two (a part of the body, a person in front of
tape or a reflection) leaves a measurement no filter takes, and a filter is born beside the
person's track; the new one can then win the person's measurements while the old one starves
and is deleted by the τ rule, and the person's identity (and a guard's marker evidence) would
go with it. A filter born within ``stitch_birth_m`` of a confirmed track has it as its parent;
when a confirmed track is deleted as stale, its nearest child born within ``stitch_within_s``
and still within ``stitch_keep_m`` of it goes on with its id, start time and marker evidence
(``stitch_birth_m`` 0 disables this).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from darkpath.fusion import kernels
from darkpath.fusion.errors import FusionInputError
from darkpath.fusion.params import DeletionParams
from darkpath.schemas.tracks import TRACK_CONFIRMED, TRACK_TENTATIVE

if TYPE_CHECKING:
    from darkpath.fusion.store import TrackStore


class MissWindow:
    """Per filter, which of its last τ frames were below the threshold: a (capacity, τ) ring
    with one shared head (every active filter sees every frame), and running counts over the
    last τ and the last ``short`` (tentative_tau) frames, so the majority test is O(k)."""

    def __init__(self, tau: int, capacity: int, short: int | None = None) -> None:
        self.tau = int(tau)
        self.short = self.tau if short is None else int(short)
        if not 1 <= self.short <= self.tau:
            raise FusionInputError(f"short window must be in 1..tau ({self.tau}), got {short}")
        self.below = np.zeros((capacity, self.tau), dtype=bool)
        self.n_long = np.zeros(capacity, dtype=np.int64)
        self.n_short = np.zeros(capacity, dtype=np.int64)
        self.head = 0

    def grow(self, capacity: int) -> None:
        extra = capacity - self.below.shape[0]
        if extra > 0:
            self.below = np.concatenate([self.below, np.zeros((extra, self.tau), dtype=bool)])
            self.n_long = np.concatenate([self.n_long, np.zeros(extra, dtype=np.int64)])
            self.n_short = np.concatenate([self.n_short, np.zeros(extra, dtype=np.int64)])

    def reset(self, slots: np.ndarray) -> None:
        self.below[slots] = False
        self.n_long[slots] = 0
        self.n_short[slots] = 0

    def push(self, slots: np.ndarray, below: np.ndarray) -> None:
        """Record one frame: ``below`` (k,) for the active ``slots`` (other slots are stale
        until ``reset``)."""
        self.head = (self.head + 1) % self.tau
        new = below.astype(np.int64)
        self.n_long[slots] += new - self.below[slots, self.head]
        self.n_short[slots] += new - self.below[slots, (self.head - self.short) % self.tau]
        self.below[slots, self.head] = below

    def count(self, slots: np.ndarray, last: int) -> np.ndarray:
        """How many of the last ``last`` frames were below, per slot."""
        if last >= self.tau:
            return self.n_long[slots]
        if last == self.short:
            return self.n_short[slots]
        cols = (self.head - np.arange(last)) % self.tau
        return self.below[np.asarray(slots)[:, None], cols[None, :]].sum(axis=1)


def majority_below(
    window: MissWindow, slots: np.ndarray, tentative: np.ndarray, params: DeletionParams
) -> np.ndarray:
    """(k,) True where the filter was below threshold in a majority of its last τ frames
    (``tentative_tau`` frames for tentative filters)."""
    return np.where(
        tentative,
        window.count(slots, params.tentative_tau) > params.tentative_tau // 2,
        window.count(slots, params.tau) > params.tau // 2,
    )


def duplicate_of_older(
    mean: np.ndarray, velocity: np.ndarray, ids: np.ndarray, params: DeletionParams
) -> np.ndarray:
    """(k,) True where a filter is close (position and velocity) to a filter with a smaller
    id this frame."""
    out = np.zeros(mean.shape[0], dtype=np.bool_)
    if out.shape[0] >= 2:
        kernels.duplicates(np.ascontiguousarray(mean, dtype=np.float64),
                           np.ascontiguousarray(velocity, dtype=np.float64),
                           np.ascontiguousarray(ids, dtype=np.int64), params.merge_distance_m,
                           params.merge_speed_mps, out)
    return out


class Deleter:
    """The end of a frame for the existing tracks: confirmation, the τ-majority rule and
    duplicate suppression."""

    def __init__(self, params: DeletionParams) -> None:
        self.params = params

    def __call__(self, store: TrackStore, frame_lml: np.ndarray) -> tuple[np.ndarray, int, int]:
        """Update the active tracks with this frame's best log marginal likelihoods
        (``frame_lml``, -inf: no measurement); delete the stale and the duplicates, a stale
        track's identity passed to its child (module docstring). Returns the surviving slots,
        how many were merged away and how many identities went on in a child."""
        p = self.params
        r = store.rows
        slots = store.bank.slots()
        lml = frame_lml[slots]
        store.misses.push(slots, lml < p.log_lik_threshold)
        r.hits[slots[np.isfinite(lml)]] += 1
        tentative = r.status[slots] == TRACK_TENTATIVE
        r.status[slots[tentative & (r.hits[slots] >= p.confirm_hits)]] = TRACK_CONFIRMED
        if store.bank.dim == 2:
            store.smooth_walk_velocity(slots)
        dup = duplicate_of_older(store.bank.mean[slots], store.velocity(slots), r.ids[slots], p)
        r.dup_count[slots] = np.where(dup, r.dup_count[slots] + 1, 0)
        merged = r.dup_count[slots] >= p.merge_frames
        stale = majority_below(store.misses, slots, r.status[slots] == TRACK_TENTATIVE, p)
        kill = merged | stale
        heirs = self._heirs(store, slots, stale & ~merged & (r.status[slots] == TRACK_CONFIRMED), kill)
        for dying, heir in heirs:
            store.inherit(heir, dying)
        if np.any(kill):
            store.delete(slots[kill])
        return slots[~kill], int(np.count_nonzero(merged)), len(heirs)

    def _heirs(self, store: TrackStore, slots: np.ndarray, dying: np.ndarray, kill: np.ndarray
               ) -> list[tuple[int, int]]:
        """(dying slot, heir slot) pairs: each dying track's nearest surviving child born within
        ``stitch_within_s`` of the dying track's time and within ``stitch_keep_m`` of it now."""
        p = self.params
        r, bank = store.rows, store.bank
        if p.stitch_birth_m <= 0 or not dying.any():
            return []
        kids = slots[~kill & (r.parent[slots] >= 0)]
        pairs: list[tuple[int, int]] = []
        for d in slots[dying].tolist():
            mine = kids[(r.parent[kids] == r.ids[d]) & (r.created[kids] >= bank.time[d] - p.stitch_within_s)]
            if mine.shape[0] == 0:
                continue
            dist = np.hypot(*(bank.mean[mine, :2] - bank.mean[d, :2]).T)
            j = int(dist.argmin())
            if dist[j] <= p.stitch_keep_m and all(int(mine[j]) != h for _, h in pairs):
                pairs.append((d, int(mine[j])))
        return pairs
