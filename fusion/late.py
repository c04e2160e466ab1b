"""Late measurements into the tracks' past: a batch too old for the filters refines history.

A batch older than ``FeederParams.max_batch_age_s`` (an outage's backlog arriving after the
link's return) cannot weight a filter that has moved on, but the history ring still holds each
track's sample from its capture time. Each of the batch's measurements is gated to the sample
nearest in time (within half a frame) of every track, with the association's gate
(association.gated_distances, the sample's covariance spread² I); mutual nearest pairs
then combine as two Gaussians, the sample (std ``spread``) and the measurement (std σ_m of
eq. 20):

    x ← x + k (z − x),  spread ← spread · σ_m / sqrt(spread² + σ_m²),  k = spread² / (spread² + σ_m²)

so a sample that coasted on prediction through the outage takes the measured position.
"""

from __future__ import annotations

import numpy as np

from darkpath.fusion.association import gated_distances
from darkpath.fusion.history import HistoryRing
from darkpath.fusion.params import GateParams


def refine_history(hist: HistoryRing, slots: np.ndarray, t: float, z: np.ndarray, gate: GateParams,
                   tolerance_s: float, zcov: np.ndarray | None = None) -> int:
    """Refine the samples of ``slots`` nearest capture time ``t`` with measurements ``z``
    (M, 2), of covariances ``zcov`` (M, 2, 2) when known (gated with them, combined with their
    mean variance in σ_m²'s place); returns how many measurements refined one."""
    if slots.shape[0] == 0 or z.shape[0] == 0:
        return 0
    valid = np.arange(hist.length)[None, :] < hist.count[slots, None]
    dt = np.where(valid, np.abs(hist.data[slots, :, 0] - t), np.inf)
    j = np.argmin(dt, axis=1)
    near = dt[np.arange(slots.shape[0]), j] <= tolerance_s
    if not near.any():
        return 0
    s, j = slots[near], j[near]
    xy, spread = hist.data[s, j, 1:3], hist.data[s, j, 3]
    d = gated_distances(z, xy, spread[:, None, None] ** 2 * np.eye(2), gate, zcov)  # (M, k)
    cols = np.arange(d.shape[1])
    m = np.argmin(d, axis=0)  # each sample's nearest measurement
    pair = np.isfinite(d[m, cols]) & (np.argmin(d, axis=1)[m] == cols)
    if not pair.any():
        return 0
    s, j, m, xy, spread = s[pair], j[pair], m[pair], xy[pair], spread[pair]
    var = spread**2
    var_m = gate.sigma**2 if zcov is None else 0.5 * (zcov[m, 0, 0] + zcov[m, 1, 1])
    k = var / (var + var_m)
    hist.data[s, j, 1:3] = xy + k[:, None] * (z[m] - xy)
    hist.data[s, j, 3] = np.sqrt(var * var_m / (var + var_m))
    return int(pair.sum())
