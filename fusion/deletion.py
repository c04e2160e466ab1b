"""Track deletion, confirmation and duplicate suppression (paper section 4).

"A filter whose cumulative weight was below the threshold for a majority of the last τ frames
is deactivated." A frame is one tracker cycle that processed at least one camera frame; a
filter's cumulative weight in it is its best log marginal likelihood over that cycle's camera
frames (−inf when no measurement was associated), compared with ``log_lik_threshold``
(log of a density in 1/m², see bank.gaussian_log_likelihood). Tentative filters use the
shorter window ``tentative_tau``. A filter is confirmed after ``confirm_hits`` frames with an
associated measurement (hits made while it was a candidate count).

Duplicates: hard assignment keeps one measurement from feeding two filters, but with several
cameras two filters can each win some of one person's measurements. A filter that stays
within ``merge_distance_m`` of an older filter, moving at a velocity within
``merge_speed_mps`` of it, for ``merge_frames`` frames in a row is deleted (crossing people
differ in velocity, so they are kept apart).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from darkpath.fusion import kernels
from darkpath.fusion.errors import FusionInputError


@dataclass(frozen=True)
class DeletionParams:
    tau: int = 10
    tentative_tau: int = 4
    log_lik_threshold: float = -4.0
    confirm_hits: int = 2
    merge_distance_m: float = 0.25
    merge_speed_mps: float = 0.5
    merge_frames: int = 5

    def __post_init__(self) -> None:
        if self.tau < 1 or self.tentative_tau < 1:
            raise FusionInputError(f"tau and tentative_tau must be >= 1, got "
                                   f"{self.tau}, {self.tentative_tau}")
        if self.tentative_tau > self.tau:
            raise FusionInputError(
                f"tentative_tau ({self.tentative_tau}) must not exceed tau ({self.tau})"
            )
        if self.confirm_hits < 1:
            raise FusionInputError(f"confirm_hits must be >= 1, got {self.confirm_hits}")
        if self.merge_distance_m < 0 or self.merge_speed_mps < 0 or self.merge_frames < 1:
            raise FusionInputError("merge_distance_m, merge_speed_mps >= 0 and merge_frames >= 1")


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
