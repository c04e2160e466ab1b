"""Merged blobs: how often one camera sees one blob for two people, and what the tracker does.

    python bench/merged_blobs.py RUN_DIR... [--set name=json]

Per run and camera: frames where two people are both visible, their boxes overlap in the image
(truth_camera.csv) and at most one measurement lies within 1 m of either (one blob for both).
Per person, over the frames where some camera merges him with another: how many frames no
reported track is paired with him within 1 m (misses, one-to-one as MOTA pairs), and of those
how many his last track still exists (coasting / tentative: kept) or is gone (deleted).
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

sys.path[0] = str(Path(__file__).resolve().parents[1])
sys.path.insert(1, str(Path(__file__).resolve().parent))

from occlusion import cache_batches, drive, fusion_settings, runs_parser  # noqa: E402

from darkpath.fusion.tracker import Tracker  # noqa: E402
from darkpath.schemas.config import fusion_params  # noqa: E402
from darkpath.schemas.tracks import TRACK_CONFIRMED  # noqa: E402


def truth_tables(run: Path):
    pos: dict[tuple[int, int], tuple[float, float]] = {}
    with open(run / "truth.csv") as f:
        for r in csv.DictReader(f):
            pos[(int(r["frame"]), int(r["actor_id"]))] = (float(r["x"]), float(r["y"]))
    cam: dict[tuple[str, int, int], tuple[float, float, int]] = {}
    with open(run / "truth_camera.csv") as f:
        for r in csv.DictReader(f):
            cam[(r["camera"], int(r["frame"]), int(r["actor_id"]))] = (
                float(r["x0"]), float(r["x1"]), int(r["visible"]))
    return pos, cam


def all_rows(run: Path, over: dict) -> list[tuple[float, np.ndarray, np.ndarray, np.ndarray, int]]:
    """Per cycle: (now, ids, mean, reported, frame) of every track (coasting ones too)."""
    z = np.load(cache_batches(run))
    tracker = Tracker(fusion_params(json.loads(str(z["fusion"])), over))
    out = []
    drive(tracker, z, lambda now, tab: out.append(
        (now, tab.ids, tab.mean, tab.reported(), tab.status == TRACK_CONFIRMED)))
    return out


def study(run: Path, over: dict) -> dict:
    fps = json.loads((run / "run.json").read_text())["fps"]
    pos, cam = truth_tables(run)
    z = np.load(cache_batches(run))
    cams = [str(c) for c in z["cams"]]
    off = np.concatenate([[0], np.cumsum(z["n"])])
    persons = sorted({p for _, p in pos})
    merged: dict[str, int] = dict.fromkeys(cams, 0)
    both_visible: dict[str, int] = dict.fromkeys(cams, 0)
    merged_frames: dict[int, set[str]] = {}
    for k in range(z["t"].shape[0]):
        c = cams[z["cam"][k]]
        f = round(float(z["t"][k]) * fps)
        vis = [p for p in persons if cam.get((c, f, p), (0, 0, 0))[2] and (f, p) in pos]
        if len(vis) < 2:
            continue
        xy = z["xy"][off[k]:off[k + 1]]
        for i, a in enumerate(vis):
            for b in vis[i + 1:]:
                both_visible[c] += 1
                ba, bb = cam[(c, f, a)], cam[(c, f, b)]
                overlap = min(ba[1], bb[1]) - max(ba[0], bb[0]) > 0
                pa, pb = np.array(pos[(f, a)]), np.array(pos[(f, b)])
                near = (np.hypot(*(xy - pa).T) < 1.0) | (np.hypot(*(xy - pb).T) < 1.0)
                if overlap and int(near.sum()) <= 1:
                    merged[c] += 1
                    merged_frames.setdefault(f, set()).add(c)
    rows = all_rows(run, over)
    times = np.array([r[0] for r in rows])
    stats = {p: {"merged_frames": 0, "miss": 0, "miss_kept": 0, "miss_gone": 0} for p in persons}
    last_id: dict[int, int] = {}
    for f in sorted({f for f, _ in pos}):
        t = f / fps
        j = int(np.argmin(np.abs(times - t)))
        if abs(times[j] - t) > 0.5 / fps:
            continue
        _, ids, mean, rep, _ = rows[j]
        here = [p for p in persons if (f, p) in pos]
        matched = _match(np.array([pos[(f, p)] for p in here]), mean[rep])
        rep_ids = ids[rep]
        for p, m in zip(here, matched, strict=True):
            if m >= 0:
                last_id[p] = int(rep_ids[m])
            if f not in merged_frames:
                continue
            s = stats[p]
            s["merged_frames"] += 1
            if m < 0:
                s["miss"] += 1
                if p in last_id and last_id[p] in set(ids.tolist()):
                    s["miss_kept"] += 1
                else:
                    s["miss_gone"] += 1
    return {"run": run.name, "both_visible": both_visible, "one_blob": merged,
            "frames_any_cam_merged": len(merged_frames),
            "frames_all_cams_merged": sum(len(v) == len(cams) for v in merged_frames.values()),
            "persons": stats}


def _match(truth: np.ndarray, tracks: np.ndarray) -> np.ndarray:
    """Per truth point, the index of its track (one-to-one, within 1 m, least total distance)
    or -1: the pairing MOTA scores."""
    from scipy.optimize import linear_sum_assignment

    out = np.full(truth.shape[0], -1)
    if truth.shape[0] == 0 or tracks.shape[0] == 0:
        return out
    d = np.hypot(*(truth[:, None, :] - tracks[None, :, :]).transpose(2, 0, 1))
    r, c = linear_sum_assignment(np.where(d < 1.0, d, 1e6))
    ok = d[r, c] < 1.0
    out[r[ok]] = c[ok]
    return out


if __name__ == "__main__":
    a = runs_parser().parse_args()
    over = fusion_settings(a.set)
    for run in a.runs:
        print(json.dumps(study(run, over)))
