"""Marker evidence of the blobs on rendered runs: per person (guard, intruder), per camera, and
for blobs near nobody or near two people, the distribution of the edge's marker score, and how
long a guard's blobs stay unmarked in a row (vest turned away or hidden).

    python bench/marker.py RUN_DIR... [--near 0.6] [--clear 1.2]

Uses the blob batches cached by bench/occlusion.py (``batches_occl.npz``). A blob belongs to a
person when that person's foot point is within ``--near`` metres and every other person is
more than ``--clear`` away; "two" is a blob within ``--near`` of one person and ``--clear`` of
another (people passing), "none" a blob more than ``--clear`` from everybody.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path[0] = str(Path(__file__).resolve().parents[1])

from bench.occlusion import cache_batches, load_truth  # noqa: E402

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


def blob_owners(run: Path, near: float, clear: float) -> dict:
    z = np.load(cache_batches(run))
    truth, _ = load_truth(run)
    info = json.loads((run / "run.json").read_text())
    guards = set(info["guard_ids"])
    times = np.unique(truth[:, 0])
    off = np.concatenate([[0], np.cumsum(z["n"])])
    pids = np.unique(truth[:, 1]).astype(int)
    rows = []  # (batch k, camera, t, score, owner: pid | -1 none | -2 two)
    for k in range(z["t"].shape[0]):
        xy = z["xy"][off[k]:off[k + 1]]
        if not len(xy):
            continue
        tt = times[np.argmin(np.abs(times - z["t"][k]))]
        tr = truth[truth[:, 0] == tt]
        d = np.hypot(*(xy[:, None, :] - tr[None, :, 2:4]).transpose(2, 0, 1))
        srt = np.sort(d, axis=1)
        nearest = tr[np.argmin(d, axis=1), 1].astype(int)
        second = srt[:, 1] if srt.shape[1] > 1 else np.full(len(xy), np.inf)
        for i, s in enumerate(z["mk"][off[k]:off[k + 1]]):
            if srt[i, 0] <= near and second[i] > clear:
                owner = int(nearest[i])
            elif srt[i, 0] <= near:
                owner = -2
            elif srt[i, 0] > clear:
                owner = -1
            else:
                continue
            rows.append((k, int(z["cam"][k]), float(z["t"][k]), float(s), owner))
    return {"rows": rows, "guards": guards, "pids": pids, "cams": [str(c) for c in z["cams"]]}


def describe(s: np.ndarray) -> dict:
    if s.size == 0:
        return {"n": 0}
    return {"n": int(s.size), "mean": round(float(s.mean()), 3),
            "q": [round(float(q), 3) for q in np.quantile(s, QUANTILES)],
            "zero": round(float((s < 0.05).mean()), 3), "one": round(float((s > 0.95).mean()), 3),
            "mid": round(float(((s >= 0.05) & (s <= 0.95)).mean()), 3)}


def unmarked_runs(t: np.ndarray, s: np.ndarray) -> list[float]:
    """Durations (s) of maximal stretches of consecutive blobs (one camera) with score < 0.05."""
    out, start, prev = [], None, None
    for ti, si in zip(t, s, strict=True):
        if si < 0.05:
            if start is None:
                start = ti
            prev = ti
        elif start is not None:
            out.append(prev - start)
            start = None
    if start is not None:
        out.append(prev - start)
    return out


def report(run: Path, near: float, clear: float) -> dict:
    b = blob_owners(run, near, clear)
    r = np.array(b["rows"], float).reshape(-1, 5)
    out: dict = {"run": run.name}
    for pid in b["pids"]:
        role = "guard" if pid in b["guards"] else "other"
        sel = r[r[:, 4] == pid]
        key = f"{role}{pid}"
        out[key] = describe(sel[:, 3])
        for c, cam in enumerate(b["cams"]):
            sc = sel[sel[:, 1] == c]
            out[f"{key}/{cam}"] = describe(sc[:, 3])
            if role == "guard" and sc.size:
                runs = unmarked_runs(sc[:, 2], sc[:, 3])
                out[f"{key}/{cam}"]["unmarked_runs_s"] = {
                    "n": len(runs), "max": round(max(runs, default=0.0), 2),
                    "p90": round(float(np.percentile(runs, 90)) if runs else 0.0, 2)}
    out["two"] = describe(r[r[:, 4] == -2, 3])
    out["none"] = describe(r[r[:, 4] == -1, 3])
    return out


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--near", type=float, default=0.6)
    ap.add_argument("--clear", type=float, default=1.2)
    a = ap.parse_args()
    for run in a.runs:
        print(json.dumps(report(run, a.near, a.clear)))
