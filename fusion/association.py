"""Nearest-neighbour hard gating of one camera frame's measurements to the filters (section 4).

The gate. Filter k predicts a measurement with covariance S_k = Σ_k + σ_m² I, Σ_k the
covariance of its particles (with the edge's per-blob ground covariance R_m, S_mk = Σ_k + R_m:
a far person's blob, uncertain along its camera's ray, is gated along that ray). Measurement z
is inside the gate of filter k when its Mahalanobis distance sqrt((z − μ_k)ᵀ S_k⁻¹ (z − μ_k))
is at most ``sigmas`` (1.5: the paper's "within 1.5 standard deviations"), or when its plain
distance |z − μ_k| is at most ``floor_m``. The floor keeps a compact filter from starving: with
a tight cloud S_k → σ_m² I, and a 2-D 1.5σ gate holds only 1 − exp(−1.125) ≈ 68 % of the
filter's own measurements, so a filter would lose a third of its person's measurements and die.
The default floor, 1.25 m, was chosen by measurement on the ETH/UCY walkers at 2.5 Hz
(tests/fusion/test_eth_ucy.py): MOTA rose from about 0.68 (floor 0.5 m) to 0.94 (1.25 m);
nearest-mean assignment keeps neighbours apart.

The assignment. Each measurement goes to at most one filter (hard), one whose gate holds it,
by distance to the filter mean. Within one camera frame a filter takes at most one measurement
(a camera sees a person once), so two filters close together cannot both be fed by one
person. Conflicts (two gated measurements nearest to one filter) are resolved on the one
(M, K) distance matrix of the frame, either
- ``"optimal"`` (default): global nearest neighbour, the most gated pairs with the least total
  distance (Hungarian algorithm, compiled: kernels.optimal_assign); or
- ``"greedy"``: the literal reading, closest pair first, in rounds of mutual nearest pairs.
On the ETH/UCY walkers (tests/fusion/test_eth_ucy.py) "optimal" made about a third fewer
identity switches than "greedy" among people walking in groups. Measurements of one person
from several cameras arrive as separate frames and may all update the same filter.

The friendly marker (an addition to the paper). Given the blobs' marker scores and each
filter's belief that it is a friendly (friendly.FriendlyEvidence.belief), every gated pair's
distance gains ``MarkerParams.weight_m`` metres per nat of friendly.marker_penalty: an unmarked blob
costs a filter that is surely a guard's up to log((1 − marker_false) / marker_miss) ≈ 2.9 nats
(defaults), 2.3 at a steady guard's evidence 0.95: with the default 1 m per nat that is more
than the gate floor, so when a guard and an intruder pass, a guard's filter takes the marked
blob whenever one is in its gate (evidence 0.7, a few marked views: about 1.1 m). On the
rendered arena runs (bench/marker.py) 97-99 % of a guard's blobs are marked (up to 6 % unmarked
in one camera, for up to 1.7 s) and 99 % of an intruder's alone are not; 0.5-2 m per nat gave
the same identities there (bench/occlusion.py), 0.2 too little.
The gate is unchanged and the assignment still takes the most gated pairs first, so a term
can only choose between blobs, never starve a filter: a guard whose marker is out of sight
keeps his unmarked blob when no other filter wants it. With every belief 0 (no marker in use,
or no filter has shown it) the term is not computed and the association is the paper's.
"""

from __future__ import annotations

import numpy as np

from darkpath.fusion import kernels
from darkpath.fusion.errors import FusionInputError
from darkpath.fusion.friendly import FriendlyEvidence, marker_penalty
from darkpath.fusion.params import GateParams, MarkerParams


def _checked(z: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, ...]:
    """Contiguous float64 measurements (M, 2), means (K, 2), covariances (K, 2, 2), or a
    FusionInputError naming the one that is off."""
    z = np.ascontiguousarray(z, dtype=np.float64)
    mean = np.ascontiguousarray(mean, dtype=np.float64)
    cov = np.ascontiguousarray(cov, dtype=np.float64)
    if z.ndim != 2 or z.shape[1] != 2:
        raise FusionInputError(f"z must be (M, 2), got shape {z.shape}")
    if mean.ndim != 2 or mean.shape[1] != 2:
        raise FusionInputError(f"mean must be (K, 2), got shape {mean.shape}")
    if cov.shape != (mean.shape[0], 2, 2):
        raise FusionInputError(f"cov must be ({mean.shape[0]}, 2, 2), got {cov.shape}")
    return z, mean, cov


def distance_matrices(
    z: np.ndarray, mean: np.ndarray, cov: np.ndarray, measurement_sigma: float
) -> tuple[np.ndarray, np.ndarray]:
    """Euclidean (M, K) and Mahalanobis (M, K) distances of measurements to filter means."""
    z, mean, cov = _checked(z, mean, cov)
    d = z[:, None, :] - mean[None, :, :]
    var = float(measurement_sigma) ** 2
    a = cov[:, 0, 0] + var
    b = 0.5 * (cov[:, 0, 1] + cov[:, 1, 0])
    c = cov[:, 1, 1] + var
    det = a * c - b * b
    dx, dy = d[..., 0], d[..., 1]
    m2 = (c * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det
    return np.hypot(dx, dy), np.sqrt(np.maximum(m2, 0.0))


def greedy_assign(cost: np.ndarray) -> np.ndarray:
    """One-to-one greedy assignment on ``cost`` (M, K), inf meaning forbidden.

    Repeatedly takes every mutual nearest pair (row's best column whose best row is that row);
    the global minimum is always such a pair, so each round makes progress, and the result is
    the greedy smallest-cost-first matching. Returns (M,) column per row, -1 where none.
    """
    cost = np.array(cost, dtype=np.float64, copy=True)
    m, k = cost.shape
    out = np.full(m, -1, dtype=np.int64)
    if m == 0 or k == 0:
        return out
    rows = np.arange(m)
    while True:
        best_col = np.argmin(cost, axis=1)
        ok = np.isfinite(cost[rows, best_col])
        if not np.any(ok):
            return out
        best_row = np.argmin(cost, axis=0)
        mutual = ok & (best_row[best_col] == rows)
        if not np.any(mutual):  # unreachable for finite costs; guards against NaN
            return out
        r = rows[mutual]
        col = best_col[mutual]
        out[r] = col
        cost[r, :] = np.inf
        cost[:, col] = np.inf


def optimal_assign(cost: np.ndarray) -> np.ndarray:
    """One-to-one assignment on ``cost`` (M, K), inf meaning forbidden, with the most allowed
    pairs and, among those, the least total cost (Hungarian algorithm, kernels.optimal_assign).
    Returns (M,) column per row, -1 where none."""
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    if cost.ndim != 2:
        raise FusionInputError(f"cost must be (M, K), got shape {cost.shape}")
    if np.isnan(cost).any():
        raise FusionInputError("cost must not contain NaN (inf marks a forbidden pair)")
    out = np.empty(cost.shape[0], dtype=np.int64)
    kernels.optimal_assign(cost, out)
    return out


def gated_distances(z: np.ndarray, mean: np.ndarray, cov: np.ndarray,
                    params: GateParams = GateParams(),
                    zcov: np.ndarray | None = None) -> np.ndarray:
    """(M, K) distances |z − μ_k| inside the gate of the module docstring, inf outside:
    distance_matrices and the gate in one compiled pass (no (M, K, 2) temporaries). With
    ``zcov`` (M, 2, 2), each measurement's own covariance R_m takes σ_m² I's place in S."""
    z, mean, cov = _checked(z, mean, cov)
    cost = np.empty((z.shape[0], mean.shape[0]))
    if zcov is None:
        kernels.gated_cost(z, mean, cov, float(params.sigma) ** 2, params.sigmas, params.floor_m,
                           cost)
        return cost
    zcov = np.ascontiguousarray(zcov, dtype=np.float64)
    if zcov.shape != (z.shape[0], 2, 2):
        raise FusionInputError(f"zcov must be ({z.shape[0]}, 2, 2), got {zcov.shape}")
    kernels.gated_cost_each(z, zcov, mean, cov, params.sigmas, params.floor_m, cost)
    return cost


def associate(
    z: np.ndarray,
    mean: np.ndarray,
    cov: np.ndarray,
    params: GateParams = GateParams(),
    marker: np.ndarray | None = None,
    belief: np.ndarray | None = None,
    marking: MarkerParams = MarkerParams(),
    zcov: np.ndarray | None = None,
) -> np.ndarray:
    """Assign one camera frame's measurements ``z`` (M, 2) to filters (``mean`` (K, 2),
    ``cov`` (K, 2, 2)). With ``marker`` (M,) scores in [0, 1] and ``belief`` (K,) that each
    filter is a friendly, the marker term of the module docstring (``marking``) is added.
    ``zcov`` (M, 2, 2): each measurement's covariance (None: σ_m² I). Returns (M,)
    filter index per measurement, -1 for unassociated."""
    cost = gated_distances(z, mean, cov, params, zcov)
    if marker is not None and belief is not None and marking.weight_m > 0:
        marker = np.asarray(marker, dtype=np.float64).reshape(-1)
        belief = np.asarray(belief, dtype=np.float64).reshape(-1)
        if marker.shape[0] != z.shape[0] or belief.shape[0] != mean.shape[0]:
            raise FusionInputError(
                f"marker must be ({z.shape[0]},) and belief ({mean.shape[0]},), got "
                f"{marker.shape} and {belief.shape}"
            )
        if z.shape[0] and mean.shape[0] and belief.max() > 0:
            cost += marking.weight_m * marker_penalty(marker, belief, marking.miss, marking.false)
    if params.assignment == "greedy":
        return greedy_assign(cost)
    out = np.empty(z.shape[0], dtype=np.int64)
    kernels.optimal_assign(cost, out)
    return out


class Associator:
    """The tracker's association step: one batch against the filters' moments at the
    batch's time (mean moved by velocity × lag), with the friendly marker when in use."""

    def __init__(self, gate: GateParams, marking: MarkerParams) -> None:
        self.gate = gate
        self.marking = marking

    def belief(self, friendly: FriendlyEvidence, slots: np.ndarray) -> np.ndarray | None:
        """Per filter, the belief it is a friendly (None: the marker is not used)."""
        return friendly.belief(slots, self.marking.min_marked) if self.marking.weight_m > 0 else None

    def __call__(self, z: np.ndarray, marker: np.ndarray, mean: np.ndarray, vel: np.ndarray,
                 cov: np.ndarray, lag: np.ndarray, belief: np.ndarray | None,
                 zcov: np.ndarray | None = None) -> np.ndarray:
        """(M,) filter index per measurement of ``z`` (M, 2), -1: left over."""
        if np.any(lag != 0):
            mean = mean + vel * lag[:, None]
        return associate(z, mean, cov, self.gate, marker, belief, self.marking, zcov)
