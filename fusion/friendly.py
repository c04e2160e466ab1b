"""Friendly evidence per track from the marker scores of its measurements, and what it says
about which measurement a track should take.

Guards wear a marker; the edge scores each blob in [0, 1] for it. Per track we keep a Beta
posterior over "this track carries the marker": every associated measurement with score s adds
s to α and 1 − s to β, after both are multiplied by (1 − rate), so old evidence fades with a
memory of about 1 / rate measurements. The evidence is the posterior mean
(α + 1) / (α + β + 2) in [0, 1], 0.5 with no evidence.

The marker in the association (``marker_penalty``). A blob's score s is read as a soft
observation: a guard's blob is marked except with probability ``miss`` (vest turned away or
hidden), anybody else's is marked with probability ``false`` (stray colour, or a blob merged
with a guard's), q_F(s) = s(1 − miss) + (1 − s)miss and q_N(s) = s·false + (1 − s)(1 − false).
Track k is friendly with belief b_k (its evidence, 0 while it has never shown the marker), so
the blob's likelihood under the track is L_k(s) = b_k q_F(s) + (1 − b_k) q_N(s). The penalty is
the log-likelihood ratio against "the track is not a friendly", clipped at 0:
max(0, log(q_N(s) / L_k(s))): zero for a track that is not believed friendly and for a marked
blob, up to log((1 − false) / miss) for an unmarked blob offered to a sure friendly. Only that
direction is used: blobs of a guard and an intruder merged in one view are mostly marked and
often sit at the intruder's feet, so "a marked blob is not the intruder's" would be wrong.
"""

from __future__ import annotations

import numpy as np


class FriendlyEvidence:
    def __init__(self, rate: float, capacity: int) -> None:
        self.rate = float(rate)
        self.alpha = np.zeros(capacity)
        self.beta = np.zeros(capacity)

    def grow(self, capacity: int) -> None:
        extra = capacity - self.alpha.shape[0]
        if extra > 0:
            self.alpha = np.concatenate([self.alpha, np.zeros(extra)])
            self.beta = np.concatenate([self.beta, np.zeros(extra)])

    def reset(self, slots: np.ndarray, score_sum: np.ndarray, count: np.ndarray) -> None:
        """Start slots with the evidence gathered while they were candidates."""
        self.alpha[slots] = score_sum
        self.beta[slots] = count - score_sum

    def update(self, slots: np.ndarray, scores: np.ndarray) -> None:
        """One measurement per slot (slots unique), scores in [0, 1]."""
        s = np.clip(np.asarray(scores, dtype=np.float64), 0.0, 1.0)
        keep = 1.0 - self.rate
        self.alpha[slots] = keep * self.alpha[slots] + s
        self.beta[slots] = keep * self.beta[slots] + (1.0 - s)

    def value(self, slots: np.ndarray) -> np.ndarray:
        a, b = self.alpha[slots], self.beta[slots]
        return (a + 1.0) / (a + b + 2.0)

    def belief(self, slots: np.ndarray, min_marked: float) -> np.ndarray:
        """(K,) belief that each track is a friendly, for the association: its evidence where
        it is at least ½ (the track is believed a guard, as the scorer's default threshold) and
        its (faded) count of marked measurements α reaches ``min_marked``, else 0. A track that
        has not shown the marker, or whose weak scores only add up, is not taken for a
        friendly; with no marker in use every belief is 0 and the association is the paper's."""
        v = self.value(slots)
        return np.where((self.alpha[slots] >= min_marked) & (v >= 0.5), v, 0.0)


def marker_penalty(
    score: np.ndarray, belief: np.ndarray, miss: float, false: float
) -> np.ndarray:
    """(M, K) nats >= 0: the penalty of giving blob m (marker ``score`` (M,)) to track k
    (``belief`` (K,) that it is a friendly); see the module docstring."""
    s = np.clip(np.asarray(score, dtype=np.float64), 0.0, 1.0)[:, None]
    b = np.asarray(belief, dtype=np.float64)[None, :]
    q_f = s * (1.0 - miss) + (1.0 - s) * miss
    q_n = s * false + (1.0 - s) * (1.0 - false)
    return np.maximum(np.log(q_n / (b * q_f + (1.0 - b) * q_n)), 0.0)
