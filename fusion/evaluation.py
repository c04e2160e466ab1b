"""Scoring tracks against ground truth: MOTA, MOTP, IDF1 (py-motmetrics) and HOTA.

Inputs are plain arrays: truth rows (t, id, x, y) and track rows (t, track_id, x, y). The
evaluation frames are the distinct truth times. A track row belongs to the truth frame
nearest in time, if within half a frame interval (the median truth interval); a track with
several rows in one frame keeps the one nearest in time. A truth frame with no track rows
counts all its objects as misses. Distances are ground-plane metres; a pair farther than
``threshold_m`` (1 m) cannot match.

MOTA, MOTP (mean distance of matches, metres: lower is better) and IDF1 come from
py-motmetrics 1.4, fed our own distance matrices (its ``norm2squared_matrix`` is not used;
motmetrics 1.4 works with numpy 2.4 and pandas 3 for what is used here: MOTAccumulator.update
and metrics.compute).

HOTA follows Luiten et al. (IJCV 2021), with similarity S = max(0, 1 − d / threshold_m):
per frame, truth and tracks are matched by the Hungarian algorithm maximising S weighted by
the global alignment score of each (truth id, track id) pair (the fraction of frames the two
are potentially matched, from S over the whole sequence); for each localisation threshold
α ∈ {0.05, 0.10, ..., 0.95} the matches with S ≥ α are true positives, DetA = TP / (TP + FN +
FP), AssA = mean over TPs of TPA / (TPA + FNA + FPA) of the pair, HOTA_α = sqrt(DetA·AssA);
HOTA, DetA and AssA are the means over α; LocA (mean similarity of the true positives) is the
mean over the α that have any.
"""

from __future__ import annotations

from dataclasses import dataclass

import motmetrics as mm
import numpy as np
from scipy.optimize import linear_sum_assignment

from darkpath.fusion.errors import FusionInputError

ALPHAS = np.arange(0.05, 0.99, 0.05)


@dataclass
class Frames:
    """Per evaluation frame: truth ids and positions, track ids and positions."""

    times: np.ndarray
    gt_ids: list[np.ndarray]
    gt_xy: list[np.ndarray]
    tr_ids: list[np.ndarray]
    tr_xy: list[np.ndarray]


def _rows(a: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.size == 0:
        return np.zeros((0, 4))
    if a.ndim != 2 or a.shape[1] < 4:
        raise FusionInputError(f"{name} must be (n, 4) rows t, id, x, y; got shape {a.shape}")
    a = a[:, :4]
    if not np.all(np.isfinite(a)):
        raise FusionInputError(f"{name} holds NaN or infinite values")
    return a


def frames_from_rows(truth: np.ndarray, tracks: np.ndarray) -> Frames:
    """Group truth and track rows into evaluation frames (see the module docstring)."""
    truth = _rows(truth, "truth")
    tracks = _rows(tracks, "tracks")
    if truth.shape[0] == 0:
        raise FusionInputError("truth is empty: nothing to score against")
    times, gt_frame = np.unique(truth[:, 0], return_inverse=True)
    n = times.shape[0]
    pairs = np.unique(np.column_stack([gt_frame, truth[:, 1]]), axis=0)
    if pairs.shape[0] != truth.shape[0]:
        raise FusionInputError(
            f"truth has {truth.shape[0] - pairs.shape[0]} duplicate (t, id) rows"
        )
    half = 0.5 * (float(np.median(np.diff(times))) if n > 1 else 1.0)
    tr_frame = np.full(tracks.shape[0], -1, dtype=np.int64)
    if tracks.shape[0]:
        j = np.clip(np.searchsorted(times, tracks[:, 0]), 1, max(n - 1, 1))
        if n == 1:
            near = np.zeros(tracks.shape[0], dtype=np.int64)
        else:
            left_closer = (tracks[:, 0] - times[j - 1]) <= (times[j] - tracks[:, 0])
            near = np.where(left_closer, j - 1, j)
        ok = np.abs(tracks[:, 0] - times[near]) <= half + 1e-9
        tr_frame[ok] = near[ok]
    keep = tr_frame >= 0
    tr = tracks[keep]
    tf = tr_frame[keep]
    # One row per (frame, track id): the nearest in time.
    gap = np.abs(tr[:, 0] - times[tf])
    order = np.lexsort((gap, tr[:, 1], tf))
    tr, tf = tr[order], tf[order]
    first = np.ones(tr.shape[0], dtype=bool)
    first[1:] = (tf[1:] != tf[:-1]) | (tr[1:, 1] != tr[:-1, 1])
    tr, tf = tr[first], tf[first]
    g_order = np.argsort(gt_frame, kind="stable")
    g_split = np.searchsorted(gt_frame[g_order], np.arange(1, n))
    t_split = np.searchsorted(tf, np.arange(1, n))
    g_parts = np.split(truth[g_order], g_split)
    t_parts = np.split(tr, t_split)
    return Frames(
        times=times,
        gt_ids=[g[:, 1].astype(np.int64) for g in g_parts],
        gt_xy=[g[:, 2:4] for g in g_parts],
        tr_ids=[x[:, 1].astype(np.int64) for x in t_parts],
        tr_xy=[x[:, 2:4] for x in t_parts],
    )


def _dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])


def clear_mot(frames: Frames, threshold_m: float = 1.0) -> dict[str, float]:
    """MOTA, MOTP (metres), IDF1 and the counts behind them, from py-motmetrics."""
    acc = mm.MOTAccumulator(auto_id=True)
    for gi, gx, ti, tx in zip(frames.gt_ids, frames.gt_xy, frames.tr_ids, frames.tr_xy,
                              strict=True):
        d = _dist(gx, tx)
        d[d > threshold_m] = np.nan
        acc.update(gi.tolist(), ti.tolist(), d)
    names = ["mota", "motp", "idf1", "idp", "idr", "precision", "recall", "num_switches",
             "num_false_positives", "num_misses", "num_objects", "num_matches",
             "mostly_tracked", "mostly_lost", "num_unique_objects"]
    summary = mm.metrics.create().compute(acc, metrics=names, name="all")
    out = {k: float(summary[k].iloc[0]) for k in names}
    out["motp_m"] = out.pop("motp")
    return out


def hota(frames: Frames, threshold_m: float = 1.0) -> dict[str, float]:
    """HOTA, DetA, AssA, LocA averaged over α (see the module docstring)."""
    gt_all = np.unique(np.concatenate(frames.gt_ids)) if frames.gt_ids else np.zeros(0)
    tr_cat = [x for x in frames.tr_ids if x.size]
    tr_all = np.unique(np.concatenate(tr_cat)) if tr_cat else np.zeros(0, dtype=np.int64)
    ng, nt = gt_all.shape[0], tr_all.shape[0]
    n_gt_dets = sum(int(g.shape[0]) for g in frames.gt_ids)
    n_tr_dets = sum(int(t.shape[0]) for t in frames.tr_ids)
    if nt == 0 or n_gt_dets == 0:
        return {"hota": 0.0, "deta": 0.0, "assa": 0.0, "loca": 0.0}
    sims: list[np.ndarray] = []
    gidx: list[np.ndarray] = []
    tidx: list[np.ndarray] = []
    potential = np.zeros((ng, nt))
    gt_count = np.zeros(ng)
    tr_count = np.zeros(nt)
    for gi, gx, ti, tx in zip(frames.gt_ids, frames.gt_xy, frames.tr_ids, frames.tr_xy,
                              strict=True):
        g = np.searchsorted(gt_all, gi)
        t = np.searchsorted(tr_all, ti)
        s = np.maximum(0.0, 1.0 - _dist(gx, tx) / threshold_m)
        sims.append(s)
        gidx.append(g)
        tidx.append(t)
        gt_count[g] += 1
        tr_count[t] += 1
        if s.size:
            denom = s.sum(axis=1, keepdims=True) + s.sum(axis=0, keepdims=True) - s
            frac = np.divide(s, denom, out=np.zeros_like(s), where=denom > 1e-12)
            np.add.at(potential, (g[:, None], t[None, :]), frac)
    align = potential / (gt_count[:, None] + tr_count[None, :] - potential)
    na = ALPHAS.shape[0]
    tp = np.zeros(na)
    loc = np.zeros(na)
    matches = np.zeros((na, ng, nt))
    for s, g, t in zip(sims, gidx, tidx, strict=True):
        if s.size == 0:
            continue
        score = align[g[:, None], t[None, :]] * s
        r, c = linear_sum_assignment(-score)
        sv = s[r, c]
        pos = score[r, c] > 0
        r, c, sv = r[pos], c[pos], sv[pos]
        for a_i, alpha in enumerate(ALPHAS):
            ok = sv >= alpha - 1e-10
            tp[a_i] += ok.sum()
            loc[a_i] += sv[ok].sum()
            np.add.at(matches[a_i], (g[r[ok]], t[c[ok]]), 1)
    fn = n_gt_dets - tp
    fp = n_tr_dets - tp
    deta = tp / np.maximum(tp + fn + fp, 1)
    assa = np.zeros(na)
    for a_i in range(na):
        mc = matches[a_i]
        a = mc / np.maximum(gt_count[:, None] + tr_count[None, :] - mc, 1)
        assa[a_i] = (mc * a).sum() / max(tp[a_i], 1)
    has = tp > 0
    loca = float(np.mean(loc[has] / tp[has])) if np.any(has) else 0.0
    h = np.sqrt(deta * assa)
    return {"hota": float(h.mean()), "deta": float(deta.mean()), "assa": float(assa.mean()),
            "loca": loca}


def evaluate(
    truth: np.ndarray, tracks: np.ndarray, threshold_m: float = 1.0
) -> dict[str, float]:
    """All metrics for truth rows (t, id, x, y) and track rows (t, track_id, x, y)."""
    if not threshold_m > 0:
        raise FusionInputError(f"threshold_m must be > 0, got {threshold_m}")
    frames = frames_from_rows(truth, tracks)
    out = clear_mot(frames, threshold_m)
    out.update(hota(frames, threshold_m))
    out["num_frames"] = float(frames.times.shape[0])
    return out
