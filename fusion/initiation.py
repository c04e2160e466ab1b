"""Track initiation from unassociated measurements (paper section 4).

"Cluster unassociated measurements over a few frames; a cluster that persists starts a new
filter." Read here as: each frame (one tracker cycle, gathering the leftovers of every camera),
leftovers closer than ``radius_m`` are joined into clusters (connected components, so one
person seen by two cameras is one cluster). Clusters are matched one-to-one, nearest first, to
candidates from earlier frames, predicted with the velocity their first and last points show,
shrunk toward a walking prior (shrink_velocity: over 0.1 s at σ 0.15 m a two-point velocity
is mostly noise, ~2 m/s), within ``radius_m`` plus three posterior std of that velocity times
the time since (a candidate with a single point: up to ``max_speed_mps``). Without that a
candidate loses its person in the next frame and the person's first points are lost with it.
A candidate matched in at least ``hits`` of the last ``window`` frames (K of N) whose first
and last points are at least ``min_span_s`` apart becomes a birth; one with no match in the
last ``window`` frames is forgotten. Each candidate keeps its last ``past_length`` cluster
points (t, x, y; one per matched frame, the cluster's mean), and a birth hands them on: they
are the person's track before the filter starts. The time span makes persistence mean the
same at 2.5 Hz and at 15 Hz (K of N alone counts frames, so a fast camera would start filters
on a fraction of a second of clutter).
Candidates are a bounded array store.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from darkpath.fusion import kernels
from darkpath.fusion.association import greedy_assign
from darkpath.fusion.errors import FusionInputError
from darkpath.fusion.params import InitiationParams


@dataclass
class Births:
    """Candidates that persisted: where, when, how fast, on how many points."""

    xy: np.ndarray  # (k, 2) last cluster position
    t: np.ndarray  # (k,) time of that position
    velocity: np.ndarray  # (k, 2) first-to-last estimate (0 for a single time)
    baseline_s: np.ndarray  # (k,) time between first and last point
    hits: np.ndarray  # (k,) frames the candidate was matched in
    marker_sum: np.ndarray  # (k,) sum of marker scores of its measurements
    marker_count: np.ndarray  # (k,) number of its measurements
    # the cluster points, oldest first: (k, L) times, (k, L, 2) positions, (k,) how many of
    # the L are set (NaN after them); None: no points kept (a birth made by hand)
    past_t: np.ndarray | None = None
    past_xy: np.ndarray | None = None
    past_n: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    def past(self, i: int) -> np.ndarray:
        """The cluster points of birth ``i``, oldest first: (n, 3) t, x, y."""
        if self.past_n is None or self.past_t is None or self.past_xy is None:
            return np.zeros((0, 3))
        n = int(self.past_n[i])
        return np.column_stack([self.past_t[i, :n], self.past_xy[i, :n]])


_NO_BIRTHS = Births(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0),
                    np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0, dtype=np.int64),
                    np.zeros((0, 1)), np.zeros((0, 1, 2)), np.zeros(0, dtype=np.int64))


def cluster_frame(xy: np.ndarray, radius_m: float) -> tuple[np.ndarray, int]:
    """Connected components of the graph joining measurements closer than ``radius_m``.
    Returns (label per measurement, number of clusters)."""
    xy = np.ascontiguousarray(xy, dtype=np.float64)
    labels = np.empty(xy.shape[0], dtype=np.int64)
    n = kernels.radius_components(xy, float(radius_m), labels) if xy.shape[0] else 0
    return labels, int(n)


class Initiator:
    """Candidate store and the per-frame K-of-N step."""

    def __init__(self, params: InitiationParams = InitiationParams(), sigma: float = 0.15) -> None:
        self.params = params
        self.sigma = float(sigma)  # σ_m of a cluster point (GateParams.sigma), metres
        self.first_xy = np.zeros((0, 2))
        self.first_t = np.zeros(0)
        self.last_xy = np.zeros((0, 2))
        self.last_t = np.zeros(0)
        self.mask = np.zeros(0, dtype=np.int64)
        self.hits = np.zeros(0, dtype=np.int64)
        self.marker_sum = np.zeros(0)
        self.marker_count = np.zeros(0, dtype=np.int64)
        # cluster points: a ring of past_length (t, x, y) per candidate; point k of a
        # candidate (counting from 0) is at k % past_length, past_count counts all it had
        self.past = np.zeros((0, params.past_length, 3))
        self.past_count = np.zeros(0, dtype=np.int64)
        self.dropped = 0

    def __len__(self) -> int:
        return int(self.mask.shape[0])

    def _velocity(self) -> tuple[np.ndarray, np.ndarray]:
        base = self.last_t - self.first_t
        ok = base > 1e-6
        v = np.zeros_like(self.last_xy)
        v[ok] = (self.last_xy[ok] - self.first_xy[ok]) / base[ok, None]
        return v, base

    def _keep(self, keep: np.ndarray) -> None:
        for name in ("first_xy", "first_t", "last_xy", "last_t", "mask", "hits", "marker_sum",
                     "marker_count", "past", "past_count"):
            setattr(self, name, getattr(self, name)[keep])

    def _remember(self, cand: np.ndarray, t: np.ndarray, xy: np.ndarray) -> None:
        """Append one cluster point to each of the candidates ``cand`` (distinct indices)."""
        pos = self.past_count[cand] % self.params.past_length
        self.past[cand, pos, 0] = t
        self.past[cand, pos, 1:] = xy
        self.past_count[cand] += 1

    def _points(self, cand: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The kept cluster points of candidates ``cand``, oldest first, NaN-padded:
        (k, L) t, (k, L, 2) xy, (k,) count."""
        length = self.params.past_length
        total = self.past_count[cand]
        n = np.minimum(total, length)
        j = np.arange(length)
        idx = (total[:, None] - n[:, None] + j[None, :]) % length
        pts = np.take_along_axis(self.past[cand], idx[..., None], axis=1)
        pts[j[None, :] >= n[:, None]] = np.nan
        return pts[..., 0].copy(), pts[..., 1:].copy(), n

    def step(self, xy: np.ndarray, t: np.ndarray, marker: np.ndarray) -> Births:
        """Feed one frame's leftovers (M, 2) with their times (M,) and marker scores (M,)."""
        p = self.params
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        marker = np.asarray(marker, dtype=np.float64).reshape(-1)
        if not (t.shape[0] == xy.shape[0] == marker.shape[0]):
            raise FusionInputError("xy, t and marker must have one row per measurement")
        if xy.shape[0] == 0 and len(self) == 0:
            return _NO_BIRTHS
        labels, n_clusters = cluster_frame(xy, p.radius_m)
        count = np.bincount(labels, minlength=n_clusters).astype(np.float64)
        c_xy = np.stack(
            [np.bincount(labels, xy[:, 0], n_clusters), np.bincount(labels, xy[:, 1], n_clusters)],
            axis=1,
        ) / np.maximum(count, 1)[:, None]
        c_t = np.bincount(labels, t, n_clusters) / np.maximum(count, 1)
        c_marker = np.bincount(labels, marker, n_clusters)

        q = len(self)
        match = np.full(n_clusters, -1, dtype=np.int64)
        if q and n_clusters:
            v, base = self._velocity()
            dt = c_t[None, :] - self.last_t[:, None]
            v, v_std = shrink_velocity(v, base, self.sigma, p.speed_sigma_mps)
            pred = self.last_xy[:, None, :] + v[:, None, :] * dt[..., None]
            d = np.hypot(*(c_xy[None, :, :] - pred).transpose(2, 0, 1))
            # How far the candidate may have gone beyond its prediction: a single point, any
            # walking speed; else three posterior std of its velocity (at most that speed).
            slack = np.where(self.hits == 1, p.max_speed_mps,
                             np.minimum(3.0 * v_std, p.max_speed_mps))
            gate = p.radius_m + slack[:, None] * np.abs(dt)
            col = greedy_assign(np.where(d <= gate, d, np.inf))  # candidate -> cluster
            has = col >= 0
            match[col[has]] = np.flatnonzero(has)

        full = (1 << p.window) - 1
        self.mask = (self.mask << 1) & full
        hit = match >= 0
        cand = match[hit]
        self.mask[cand] |= 1
        self.hits[cand] += 1
        self.last_xy[cand] = c_xy[hit]
        self.last_t[cand] = c_t[hit]
        self.marker_sum[cand] += c_marker[hit]
        self.marker_count[cand] += count[hit].astype(np.int64)
        self._remember(cand, c_t[hit], c_xy[hit])

        new = ~hit
        k = int(np.count_nonzero(new))
        if k:
            self.first_xy = np.concatenate([self.first_xy, c_xy[new]])
            self.first_t = np.concatenate([self.first_t, c_t[new]])
            self.last_xy = np.concatenate([self.last_xy, c_xy[new]])
            self.last_t = np.concatenate([self.last_t, c_t[new]])
            self.mask = np.concatenate([self.mask, np.ones(k, dtype=np.int64)])
            self.hits = np.concatenate([self.hits, np.ones(k, dtype=np.int64)])
            self.marker_sum = np.concatenate([self.marker_sum, c_marker[new]])
            self.marker_count = np.concatenate([self.marker_count, count[new].astype(np.int64)])
            self.past = np.concatenate([self.past, np.zeros((k, p.past_length, 3))])
            self.past_count = np.concatenate([self.past_count, np.zeros(k, dtype=np.int64)])
            self._remember(np.arange(q, q + k), c_t[new], c_xy[new])

        v, base = self._velocity()
        persisted = (np.bitwise_count(self.mask) >= p.hits) & (base >= p.min_span_s - 1e-9)
        past_t, past_xy, past_n = self._points(np.flatnonzero(persisted))
        births = Births(
            xy=self.last_xy[persisted].copy(),
            t=self.last_t[persisted].copy(),
            velocity=v[persisted],
            baseline_s=base[persisted],
            hits=self.hits[persisted].copy(),
            marker_sum=self.marker_sum[persisted].copy(),
            marker_count=self.marker_count[persisted].copy(),
            past_t=past_t,
            past_xy=past_xy,
            past_n=past_n,
        )
        keep = ~persisted & (self.mask != 0)
        if np.count_nonzero(keep) > p.max_candidates:
            # Oldest first to go: keep the most recently seen candidates.
            order = np.argsort(-self.last_t[keep], kind="stable")
            idx = np.flatnonzero(keep)[order[: p.max_candidates]]
            self.dropped += int(np.count_nonzero(keep)) - p.max_candidates
            keep = np.zeros_like(keep)
            keep[idx] = True
        self._keep(keep)
        return births


def shrink_velocity(
    v: np.ndarray, baseline_s: np.ndarray, measurement_sigma: float, prior_speed_sigma: float
) -> tuple[np.ndarray, np.ndarray]:
    """Combine a two-point velocity estimate with a zero-mean prior N(0, s0² I) per axis.

    The estimate from positions ``baseline_s`` apart has per-axis std s_m = √2 σ_m / baseline;
    the posterior mean is v s0² / (s0² + s_m²) and its std s0 s_m / sqrt(s0² + s_m²). A short
    baseline (high frame rate, K = 2) then starts from a near-zero velocity with the prior's
    spread instead of a velocity that is mostly measurement noise.
    Returns (velocity (k, 2), std (k,)).
    """
    s0 = float(prior_speed_sigma)
    ok = baseline_s > 1e-6
    sm = np.sqrt(2.0) * measurement_sigma / np.where(ok, baseline_s, 1.0)
    gain = np.where(ok, s0 * s0 / (s0 * s0 + sm * sm), 0.0)
    std = np.where(ok, s0 * sm / np.sqrt(s0 * s0 + sm * sm), s0)
    return v * gain[:, None], std


def unexplained(xy: np.ndarray, hidden: np.ndarray, filters_xy: np.ndarray,
                radius_m: float, start_tracks: bool = True) -> np.ndarray:
    """(M,) bool: which of a frame's leftovers go on to initiation. A foot-hidden one's
    ground point is a guess along the camera ray (on rendered arena video: median error
    0.6 m, 90th percentile 1.4 m, past the gate; behind the office site's desks and walls
    2-5 m), so within ``radius_m`` (``HiddenParams.explain_m``) of a filter or of a seen
    leftover of the same frame it is that person seen badly, not a new one; kept, it would
    start a ghost track beside him that only such guesses feed. Farther from everyone it is
    kept only with ``start_tracks`` (``HiddenParams.start_tracks``): a person entering with
    his feet cut by the image border then starts a track before his feet show, and a guess
    metres behind an obstacle from a person nobody tracks yet starts a false one."""
    if not start_tracks:
        return ~hidden
    keep = ~hidden
    if radius_m <= 0 or keep.all():
        return np.ones(hidden.shape[0], dtype=bool)
    cand = np.flatnonzero(hidden)
    others = np.concatenate([filters_xy.astype(np.float64), xy[keep]])
    if others.shape[0]:
        d2 = ((xy[cand, None, :] - others[None, :, :]) ** 2).sum(axis=2).min(axis=1)
        far = d2 > radius_m * radius_m
    else:
        far = np.ones(cand.shape[0], dtype=bool)
    keep[cand[far]] = True
    return keep
