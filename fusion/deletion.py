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

from fusion import kernels
from fusion.errors import FusionInputError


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
    """Per filter, which of its last τ frames were below the threshold (a (capacity, τ) ring
    with one shared head, since every active filter sees every frame)."""

    def __init__(self, tau: int, capacity: int) -> None:
        self.tau = int(tau)
        self.below = np.zeros((capacity, self.tau), dtype=bool)
        self.head = 0

    def grow(self, capacity: int) -> None:
        extra = capacity - self.below.shape[0]
        if extra > 0:
            self.below = np.concatenate([self.below, np.zeros((extra, self.tau), dtype=bool)])

    def reset(self, slots: np.ndarray) -> None:
        self.below[slots] = False

    def push(self, slots: np.ndarray, below: np.ndarray) -> None:
        """Record one frame: ``below`` (k,) for the active ``slots``; others get False."""
        self.head = (self.head + 1) % self.tau
        self.below[:, self.head] = False
        self.below[slots, self.head] = below

    def count(self, slots: np.ndarray, last: int) -> np.ndarray:
        """How many of the last ``last`` frames were below, per slot."""
        cols = (self.head - np.arange(min(last, self.tau))) % self.tau
        return self.below[np.asarray(slots)[:, None], cols[None, :]].sum(axis=1)


def majority_below(
    window: MissWindow, slots: np.ndarray, tentative: np.ndarray, params: DeletionParams
) -> np.ndarray:
    """(k,) True where the filter was below threshold in a majority of its last τ frames
    (``tentative_tau`` frames for tentative filters)."""
    n_full = window.count(slots, params.tau)
    out = n_full > params.tau // 2
    if np.any(tentative):
        n_tent = window.count(slots[tentative], params.tentative_tau)
        out[tentative] = n_tent > params.tentative_tau // 2
    return out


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
