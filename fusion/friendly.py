"""Friendly evidence per track from the marker scores of its measurements.

Guards wear a marker; the edge scores each blob in [0, 1] for it. Per track we keep a Beta
posterior over "this track carries the marker": every associated measurement with score s adds
s to α and 1 − s to β, after both are multiplied by (1 − rate), so old evidence fades with a
memory of about 1 / rate measurements. The evidence is the posterior mean
(α + 1) / (α + β + 2) in [0, 1], 0.5 with no evidence.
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
