"""Offline scoring: read a tracks CSV, score every track, and score a simulator run folder.

Tracks CSV (what trackers write and ``darkpath score`` reads): header ``t,track_id,x,y`` and
optionally ``role``; t seconds, x, y metres in the site frame; role ``guard`` marks a guard,
``robot`` a friendly robot (neither is scored); any other role or none is scored.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from darkpath.scorer.classifier import Calibration
from darkpath.scorer.grid import MapError, OccupancyGrid
from darkpath.scorer.metrics import GuardTrack, MetricParams, map_context, track_metrics

__all__ = [
    "RunResult",
    "Track",
    "TracksError",
    "read_tracks_csv",
    "read_truth_csv",
    "score_run",
    "score_tracks",
]


class TracksError(ValueError):
    """A tracks (or truth) CSV is malformed."""


@dataclass
class Track:
    track_id: int
    t: np.ndarray
    xy: np.ndarray
    role: str = "unknown"


def _rows(path: Path, required: tuple[str, ...]) -> tuple[list[str], list[list[str]]]:
    try:
        with path.open(newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            rows = [r for r in reader if r and any(c.strip() for c in r)]
    except FileNotFoundError as exc:
        raise TracksError(f"{path}: file not found") from exc
    except UnicodeDecodeError as exc:
        raise TracksError(f"{path}: not a text CSV file") from exc
    if header is None:
        raise TracksError(f"{path}: empty file (expected header {','.join(required)})")
    header = [h.strip().lower() for h in header]
    missing = [c for c in required if c not in header]
    if missing:
        raise TracksError(f"{path}: missing column(s) {missing}; header is {header}")
    return header, rows


def _group(path: Path, ids, t, xy, roles, in_order: bool = False) -> dict[int, Track]:
    """Rows grouped by track id, by time. ``in_order``: each track's rows must come in time
    order in the file (a tracker's output), apart from its recorded past (rows earlier than
    all before them); a row going back inside the track's span is an error."""
    tracks: dict[int, Track] = {}
    ids = np.asarray(ids, dtype=np.int64)
    t = np.asarray(t, dtype=float)
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    for tid in np.unique(ids):
        sel = np.flatnonzero(ids == tid)
        if in_order:
            ts = t[sel]
            # a row earlier than all the track's rows so far is its recorded past (written when
            # the tracker first reports it); a row back inside its span is out of order
            low = np.minimum.accumulate(ts)
            back = np.flatnonzero((np.diff(ts) < 0) & (ts[1:] > low[:-1]))
            if len(back):
                i, j = sel[back[0]], sel[back[0] + 1]
                raise TracksError(
                    f"{path}: track {tid}: time goes backwards from t={t[i]} (line {i + 2}) "
                    f"to t={t[j]} (line {j + 2}), inside the track's span; a track's rows "
                    "must be in time order"
                )
        order = sel[np.argsort(t[sel], kind="stable")]
        tt = t[order]
        dup = np.flatnonzero(np.diff(tt) == 0)
        if len(dup):
            raise TracksError(f"{path}: track {tid} has two rows at t={tt[dup[0]]}")
        # an online tracker learns roles as evidence accumulates (unknown, then guard): the
        # track's role is the last one other than unknown
        known = [roles[i] for i in order if roles[i] not in ("", "unknown")]
        role = known[-1] if known else "unknown"
        tracks[int(tid)] = Track(int(tid), tt, xy[order], role)
    return tracks


def read_tracks_csv(path: str | Path) -> dict[int, Track]:
    """Tracks by id from a ``t,track_id,x,y[,role]`` CSV (module docstring)."""
    path = Path(path)
    header, rows = _rows(path, ("t", "track_id", "x", "y"))
    col = {h: i for i, h in enumerate(header)}
    if not rows:
        raise TracksError(f"{path}: no track rows")
    ids, t, xy, roles = [], [], [], []
    for n, row in enumerate(rows, start=2):
        try:
            tv = float(row[col["t"]])
            tid_f = float(row[col["track_id"]])
            x, y = float(row[col["x"]]), float(row[col["y"]])
        except (ValueError, IndexError):
            raise TracksError(
                f"{path}: line {n}: expected numbers for t, track_id, x, y, got {row}"
            ) from None
        if not all(math.isfinite(v) for v in (tv, tid_f, x, y)) or tid_f != int(tid_f):
            raise TracksError(f"{path}: line {n}: non-finite value or non-integer track_id")
        ids.append(int(tid_f))
        t.append(tv)
        xy.append((x, y))
        roles.append(row[col["role"]].strip().lower() if "role" in col and len(row) > col["role"] else "")
    return _group(path, ids, t, xy, roles, in_order=True)


def read_truth_csv(path: str | Path) -> dict[int, Track]:
    """Actors by id from a simulator ``truth.csv`` (t,frame,actor_id,role,x,y,heading,...)."""
    path = Path(path)
    header, rows = _rows(path, ("t", "actor_id", "role", "x", "y"))
    col = {h: i for i, h in enumerate(header)}
    ids, t, xy, roles = [], [], [], []
    for n, row in enumerate(rows, start=2):
        try:
            ids.append(int(row[col["actor_id"]]))
            t.append(float(row[col["t"]]))
            xy.append((float(row[col["x"]]), float(row[col["y"]])))
            roles.append(row[col["role"]].strip().lower())
        except (ValueError, IndexError):
            raise TracksError(f"{path}: line {n}: malformed row {row}") from None
    if not ids:
        raise TracksError(f"{path}: no rows")
    return _group(path, ids, t, xy, roles)


MIN_SCORED_S = 2.0  # a track shorter than this (or with fewer than 3 rows) is not scored


def score_tracks(
    grid: OccupancyGrid,
    tracks: dict[int, Track],
    vhat: np.ndarray | None,
    calibration: Calibration | None = None,
    params: MetricParams | None = None,
    guard_ids: set[int] | None = None,
    where: str = "tracks",
) -> list[dict]:
    """Per scored track: id, role, metrics (None = missing), covert score, verdict and each
    feature's contribution to the score. Guards are the tracks with role ``guard`` (or the
    ids in ``guard_ids``). A track with fewer than 3 rows or shorter than MIN_SCORED_S gets
    verdict ``insufficient`` and no score. ``where`` names the source in errors."""
    cal = calibration or Calibration.default()
    p = params or MetricParams()
    gids = {i for i, tr in tracks.items() if tr.role == "guard"} | set(guard_ids or ())
    guards = [GuardTrack(tracks[i].t, tracks[i].xy) for i in sorted(gids) if i in tracks]
    scored = [tid for tid in sorted(tracks) if tid not in gids and tracks[tid].role != "robot"]
    if not scored:
        raise TracksError(f"{where}: no track to score: every track ({len(tracks)}) is a guard "
                          "or the robot (role column)")
    if len(scored) > 1 and all(len(tracks[tid].t) == 1 for tid in scored):
        raise TracksError(f"{where}: every track has a single row (tracks {scored[0]}, "
                          f"{scored[1]}, ...): is track_id a row number? Each track needs "
                          "its rows over time under one id")
    ctx = map_context(grid, vhat, p)
    out = []
    for tid in scored:
        tr = tracks[tid]
        try:
            m = track_metrics(grid, tr.t, tr.xy, guards, vhat, p, context=ctx).to_dict()
        except MapError as exc:
            raise MapError(f"{where}: track {tid}: {exc}") from None
        if m["n_samples"] < 3 or m["duration_s"] < MIN_SCORED_S:
            out.append({"track_id": tid, "role": tr.role, "metrics": m, "covert_score": None,
                        "verdict": "insufficient", "contributions": {},
                        "reason": f"{m['n_samples']} row(s) over {m['duration_s']:.1f} s; "
                                  f"scoring needs 3 rows over {MIN_SCORED_S} s"})
            continue
        score = cal.score(m)
        out.append(
            {
                "track_id": tid,
                "role": tr.role,
                "metrics": m,
                "covert_score": score,
                "verdict": cal.verdict(score),
                "contributions": cal.explain(m),
            }
        )
    return out


@dataclass
class RunResult:
    name: str
    label: str
    intruder_id: int
    source: str
    metrics: dict


def _pick_intruder(tracks: dict[int, Track], truth: dict[int, Track] | None, run: dict) -> int:
    """The scored track of the run's intruder: role ``intruder``, else the track closest to the
    true intruder over common times, else the longest non-guard track."""
    flagged = [i for i, tr in tracks.items() if tr.role == "intruder"]
    if flagged:
        return max(flagged, key=lambda i: len(tracks[i].t))
    cands = [i for i, tr in tracks.items() if tr.role not in ("guard", "robot")]
    if not cands:
        raise TracksError("no candidate intruder track")
    iid = run.get("intruder_id")
    if truth is not None and iid is not None and int(iid) in truth:
        ref = truth[int(iid)]

        def gap(i: int) -> float:
            tr = tracks[i]
            sel = (tr.t >= ref.t[0]) & (tr.t <= ref.t[-1])
            if sel.sum() < 3:
                return math.inf
            rx = np.interp(tr.t[sel], ref.t, ref.xy[:, 0])
            ry = np.interp(tr.t[sel], ref.t, ref.xy[:, 1])
            return float(np.hypot(tr.xy[sel, 0] - rx, tr.xy[sel, 1] - ry).mean()) - 0.01 * sel.sum()

        return min(cands, key=gap)
    return max(cands, key=lambda i: len(tracks[i].t))


SAME_PERSON_M = 1.0


def _intruder_fragments(tracks: dict[int, Track], truth: dict[int, Track] | None, run: dict) -> list[int]:
    """Every track that follows the run's true intruder (mean distance under SAME_PERSON_M
    over their common times): a tracker loses a person who hides behind an obstacle and
    starts a new track when he comes out, and the run's metric is about the person."""
    iid = run.get("intruder_id")
    if truth is None or iid is None or int(iid) not in truth:
        return [_pick_intruder(tracks, truth, run)]
    ref = truth[int(iid)]
    picked = []
    for i, tr in tracks.items():
        if tr.role in ("guard", "robot"):
            continue
        sel = (tr.t >= ref.t[0]) & (tr.t <= ref.t[-1])
        if sel.sum() < 3:
            continue
        rx = np.interp(tr.t[sel], ref.t, ref.xy[:, 0])
        ry = np.interp(tr.t[sel], ref.t, ref.xy[:, 1])
        if float(np.hypot(tr.xy[sel, 0] - rx, tr.xy[sel, 1] - ry).mean()) < SAME_PERSON_M:
            picked.append(i)
    return picked or [_pick_intruder(tracks, truth, run)]


def _merge(tracks: dict[int, Track], ids: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """One trajectory from fragments; where two overlap in time the longer one's samples win."""
    order = sorted(ids, key=lambda i: -len(tracks[i].t))
    t_all: list[np.ndarray] = []
    xy_all: list[np.ndarray] = []
    for i in order:
        tr = tracks[i]
        keep = np.ones(len(tr.t), dtype=bool)
        for t_prev in t_all:
            if len(t_prev):
                keep &= (tr.t < t_prev[0]) | (tr.t > t_prev[-1])
        t_all.append(tr.t[keep])
        xy_all.append(tr.xy[keep])
    t = np.concatenate(t_all)
    xy = np.concatenate(xy_all)
    k = np.argsort(t, kind="stable")
    t, xy = t[k], xy[k]
    uniq = np.concatenate([[True], np.diff(t) > 0])
    return t[uniq], xy[uniq]


def score_run(
    run_dir: str | Path,
    grid: OccupancyGrid,
    vhat: np.ndarray | None,
    params: MetricParams | None = None,
) -> RunResult:
    """Metrics of a simulator run's intruder (from tracks.csv if present, else truth.csv)."""
    run_dir = Path(run_dir)
    try:
        run = json.loads((run_dir / "run.json").read_text())
    except FileNotFoundError:
        raise TracksError(f"{run_dir}: no run.json") from None
    except json.JSONDecodeError as exc:
        raise TracksError(f"{run_dir}/run.json: not valid JSON: {exc}") from None
    truth = read_truth_csv(run_dir / "truth.csv") if (run_dir / "truth.csv").is_file() else None
    guard_ids = {int(g) for g in run.get("guard_ids", [])}
    if (run_dir / "tracks.csv").is_file():
        tracks = read_tracks_csv(run_dir / "tracks.csv")
        source = "tracks.csv"
        guards = [GuardTrack(tr.t, tr.xy) for tr in tracks.values() if tr.role == "guard"]
        if not guards and truth is not None:
            guards = [GuardTrack(truth[g].t, truth[g].xy) for g in guard_ids if g in truth]
        fragments = _intruder_fragments(tracks, truth, run)
        intruder = fragments[0]
        t_i, xy_i = _merge(tracks, fragments)
    elif truth is not None:
        tracks = truth
        source = "truth.csv"
        if run.get("intruder_id") is None:
            raise TracksError(f"{run_dir}/run.json: intruder_id is null")
        intruder = int(run["intruder_id"])
        if intruder not in tracks:
            raise TracksError(f"{run_dir}: intruder {intruder} not in truth.csv")
        guards = [GuardTrack(tracks[g].t, tracks[g].xy) for g in sorted(guard_ids) if g in tracks]
        t_i, xy_i = tracks[intruder].t, tracks[intruder].xy
    else:
        raise TracksError(f"{run_dir}: neither tracks.csv nor truth.csv")
    m = track_metrics(grid, t_i, xy_i, guards, vhat, params).to_dict()
    return RunResult(run_dir.name, str(run.get("label", "unknown")), intruder, source, m)
