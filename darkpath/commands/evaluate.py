"""`darkpath evaluate`: score a tracks CSV against a simulator run's truth.csv.

    darkpath evaluate --truth run/truth.csv --tracks tracks.csv [--role intruder,guard]

Prints JSON: MOTA, MOTP (metres), IDF1, HOTA (DetA, AssA, LocA) and the counts behind them,
for all actors, or per role with --role. truth.csv has columns t, frame, actor_id, role, x, y
(others ignored); the tracks CSV t, track_id, x, y and optionally role. With --role, truth is
restricted to that role; tracks are restricted by their role column when there is one (a
track's role is its latest other than unknown, as ``darkpath score`` reads it: an online
scorer learns roles late, so a track's first rows and its past carry ``unknown``), otherwise
a track row nearer (within the threshold) to an actor of another role than to any actor of
this role is left out, so other people's tracks are neither hits nor false alarms.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

from darkpath.fusion.evaluation import evaluate


class EvaluateInputError(ValueError):
    """A CSV given to `darkpath evaluate` is missing, unreadable or lacks a column."""


def _read_csv(path: Path, need: tuple[str, ...]) -> tuple[dict[str, np.ndarray], list[str]]:
    if not path.is_file():
        raise EvaluateInputError(f"{path}: no such file")
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        header = [h.strip() for h in (reader.fieldnames or [])]
        missing = [c for c in need if c not in header]
        if missing:
            raise EvaluateInputError(
                f"{path}: missing column(s) {', '.join(missing)} (has: {', '.join(header)})"
            )
        rows = [{k.strip(): (v or "").strip() for k, v in r.items() if k} for r in reader]
    cols: dict[str, np.ndarray] = {}
    for c in header:
        values = [r.get(c, "") for r in rows]
        if c == "role":
            cols[c] = np.array(values, dtype=object)
            continue
        try:
            cols[c] = np.array([float(v) for v in values], dtype=np.float64)
        except ValueError:
            if c in need:
                raise EvaluateInputError(f"{path}: column {c} holds a non-number") from None
    return cols, header


def load_truth_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Truth rows (n, 4) t, actor_id, x, y and their roles (n,) from a run's truth.csv."""
    cols, _ = _read_csv(Path(path), ("t", "actor_id", "x", "y"))
    rows = np.column_stack([cols["t"], cols["actor_id"], cols["x"], cols["y"]])
    roles = cols.get("role", np.full(rows.shape[0], "", dtype=object))
    return rows, roles


def load_tracks_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Track rows (n, 4) t, track_id, x, y and their roles (n,) or None without a role column."""
    cols, _ = _read_csv(Path(path), ("t", "track_id", "x", "y"))
    rows = np.column_stack([cols["t"], cols["track_id"], cols["x"], cols["y"]])
    return rows, cols.get("role")


def track_roles(tracks: np.ndarray, roles: np.ndarray) -> np.ndarray:
    """(n,) each row's track's role: the role of its latest row (in time, rows need not be in
    order) other than unknown or empty; unknown if none."""
    out = np.full(tracks.shape[0], "unknown", dtype=object)
    known = np.array([str(r).strip().lower() not in ("", "unknown") for r in roles], dtype=bool)
    for tid in np.unique(tracks[:, 1]):
        mine = tracks[:, 1] == tid
        sel = np.flatnonzero(mine & known)
        if sel.size:
            out[mine] = str(roles[sel[np.argmax(tracks[sel, 0])]]).strip().lower()
    return out


def _others_tracks(tracks: np.ndarray, mine: np.ndarray, others: np.ndarray,
                   threshold_m: float) -> np.ndarray:
    """(n,) True for track rows nearer to another role's actor (same time) than to ours."""
    out = np.zeros(tracks.shape[0], dtype=bool)
    if others.shape[0] == 0 or tracks.shape[0] == 0:
        return out
    for t in np.unique(tracks[:, 0]):
        sel = tracks[:, 0] == t
        o = others[np.isclose(others[:, 0], t)]
        if o.shape[0] == 0:
            continue
        m = mine[np.isclose(mine[:, 0], t)]
        xy = tracks[sel, 2:4]
        d_o = np.min(np.hypot(*(xy[:, None, :] - o[None, :, 2:4]).transpose(2, 0, 1)), axis=1)
        d_m = (np.min(np.hypot(*(xy[:, None, :] - m[None, :, 2:4]).transpose(2, 0, 1)), axis=1)
               if m.shape[0] else np.full(xy.shape[0], np.inf))
        out[np.flatnonzero(sel)] = (d_o <= threshold_m) & (d_o < d_m)
    return out


def evaluate_files(
    truth_path: str | Path, tracks_path: str | Path, roles: list[str] | None = None,
    threshold_m: float = 1.0,
) -> dict[str, dict[str, float]]:
    """Metrics keyed by role ("all" without roles)."""
    truth, t_roles = load_truth_csv(truth_path)
    tracks, k_roles = load_tracks_csv(tracks_path)
    if not roles:
        return {"all": evaluate(truth, tracks, threshold_m)}
    out: dict[str, dict[str, float]] = {}
    for role in roles:
        mine = t_roles == role
        if not np.any(mine):
            known = ", ".join(sorted({str(r) for r in t_roles})) or "none"
            raise EvaluateInputError(f"no truth rows with role {role!r} (roles: {known})")
        if k_roles is not None:
            tr = tracks[track_roles(tracks, k_roles) == role]
        else:
            tr = tracks[~_others_tracks(tracks, truth[mine], truth[~mine], threshold_m)]
        out[role] = evaluate(truth[mine], tr, threshold_m)
    return out


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="score tracks against ground truth (MOTA, IDF1, HOTA)")
    p.add_argument("--truth", required=True, type=Path, help="truth.csv of a simulator run")
    p.add_argument("--tracks", required=True, type=Path, help="tracks CSV: t,track_id,x,y[,role]")
    p.add_argument("--role", default=None,
                   help="comma-separated roles to score separately, e.g. intruder,guard")
    p.add_argument("--threshold", type=float, default=1.0, help="match distance, metres")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    roles = [r.strip() for r in args.role.split(",") if r.strip()] if args.role else None
    try:
        result = evaluate_files(args.truth, args.tracks, roles, args.threshold)
    except ValueError as e:
        print(f"darkpath evaluate: {e}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2, sort_keys=True))
    return 0
