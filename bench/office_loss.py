"""bench/office_loss: where a rendered run's tracking loss is — the edge or the tracker.

    python bench/office_loss.py RUN [--blobs RUN/blobs.csv] [--noise 0.1] [--set gate.sigma=0.3]

RUN is a `darkpath sim run` folder (truth.csv, truth_camera.csv, site.yaml); ``--blobs`` the
``darkpath replay --blobs-csv`` file of its videos. Prints:

1. The edge's raw ground points per camera against the people that camera sees (visible in
   truth_camera.csv): matched one to one within 1 m, recall, precision, false blobs per frame,
   median error (all, people under 40 px tall, foot-hidden blobs); then over all cameras, the
   person-frames seen by some camera and found by some blob within 1 m (the most any tracker
   could recall from these blobs).
2. The tracker (TrackerParams defaults, or ``--set``) on those blobs, fed as the replay
   feeds it (every camera every frame, the foot-hidden flag; no marker scores).
3. The tracker on perfect detections: every visible (person, camera) at the person's true
   ground point, then with noise of std ``noise`` × 60 / h metres (h: the person's pixel height
   in that camera; a far person's ground point errs more).
MOTA / IDF1 / FP / misses / track count by fusion/evaluation.py at 1 m.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pandas as pd
import yaml
from scipy.optimize import linear_sum_assignment

from darkpath.fusion.evaluation import evaluate
from darkpath.fusion.params import TrackerParams
from darkpath.fusion.tracker import Tracker

MATCH_M = 1.0


def parse_setting(s: str, root: object) -> tuple[str, str, object]:
    """A ``--set SECTION.NAME=VALUE``: (section, name, VALUE as the type of root.SECTION.NAME)."""
    key, value = s.split("=", 1)
    section, name = key.split(".")
    kind = type(getattr(getattr(root, section), name))
    return section, name, value.lower() == "true" if kind is bool else kind(value)


def _params(sets: list[str]) -> TrackerParams:
    p = TrackerParams()
    for s in sets:
        section, name, v = parse_setting(s, p)
        p = dataclasses.replace(p, **{section: dataclasses.replace(getattr(p, section), **{name: v})})
    return p


def edge_table(blobs: pd.DataFrame, tc: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for cam, g in tc.groupby("camera"):
        b = blobs[blobs.camera == cam]
        by_frame = {f: d for f, d in b.groupby("frame")}
        seen = g[g.visible == 1]
        tp = fn = fp = 0
        err, h, hid = [], [], []
        for f, d in seen.groupby("frame"):
            bb = by_frame.get(f)
            if bb is None:
                fn += len(d)
                continue
            D = np.hypot(d.x.to_numpy()[:, None] - bb.x.to_numpy()[None],
                         d.y.to_numpy()[:, None] - bb.y.to_numpy()[None])
            r, c = linear_sum_assignment(D)
            ok = D[r, c] <= MATCH_M
            tp += int(ok.sum())
            fn += len(d) - int(ok.sum())
            fp += len(bb) - int(ok.sum())
            err += D[r, c][ok].tolist()
            h += d.h.to_numpy()[r][ok].tolist()
            hid += bb.hidden.to_numpy()[c][ok].tolist()
        frames_seen = set(seen.frame)
        fp += sum(len(d) for f, d in by_frame.items() if f not in frames_seen)
        e, hh, hd = np.array(err), np.array(h), np.array(hid, bool)

        def med(x: np.ndarray) -> float:
            return float(np.median(x)) if x.size else float("nan")

        rows.append({"camera": cam, "visible": len(seen), "recall": tp / max(tp + fn, 1),
                     "precision": tp / max(tp + fp, 1), "false/frame": fp / max(g.frame.nunique(), 1),
                     "err_m": med(e), "err_h<40": med(e[hh < 40]) if e.size else np.nan,
                     "err_hidden": med(e[hd]) if e.size else np.nan})
    return pd.DataFrame(rows)


def union_recall(blobs: pd.DataFrame, truth: pd.DataFrame, tc: pd.DataFrame) -> tuple[float, float]:
    vis = set(map(tuple, tc[tc.visible == 1][["frame", "actor_id"]].to_numpy()))
    by_frame = {f: d[["x", "y"]].to_numpy() for f, d in blobs.groupby("frame")}
    seen = found = 0
    for f, a, x, y in truth[["frame", "actor_id", "x", "y"]].itertuples(index=False):
        seen += (f, a) in vis
        z = by_frame.get(f)
        found += z is not None and bool(np.min(np.hypot(z[:, 0] - x, z[:, 1] - y)) <= MATCH_M)
    return seen / len(truth), found / len(truth)


def track(batches: dict[int, list[tuple[str, np.ndarray, np.ndarray]]], cameras: list[str],
          params: TrackerParams, fps: float) -> pd.DataFrame:
    tr = Tracker(params)
    out = []
    for f in range(min(batches), max(batches) + 1):
        t = f / fps
        given = {c: (xy, hid) for c, xy, hid in batches.get(f, [])}
        for c in cameras:
            xy, hid = given.get(c, (np.zeros((0, 2)), np.zeros(0, bool)))
            tr.push(c, f, t, xy, None, hid)
        tab = tr.cycle(t)
        out.append(tab.rows())
    rows = np.concatenate(out) if out else np.zeros((0, 4))
    return pd.DataFrame(rows, columns=["t", "track_id", "x", "y"])


def score(truth: pd.DataFrame, tracks: pd.DataFrame) -> str:
    gt = truth[["t", "actor_id", "x", "y"]].to_numpy(np.float64)
    hyp = tracks[["t", "track_id", "x", "y"]].to_numpy(np.float64)
    m = evaluate(gt, hyp, MATCH_M)
    return (f"MOTA {m['mota']:.3f}  IDF1 {m['idf1']:.3f}  FP {int(m['num_false_positives'])}  "
            f"misses {int(m['num_misses'])}  switches {int(m['num_switches'])}  "
            f"tracks {tracks.track_id.nunique()}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--blobs", type=Path, default=None, help="darkpath replay --blobs-csv file")
    ap.add_argument("--noise", type=float, default=0.1)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.NAME=VALUE")
    a = ap.parse_args()
    run = a.run
    site = yaml.safe_load((run / "site.yaml").read_text())
    cameras = sorted(site["cameras"])
    fps = float(next(iter(site["cameras"].values())).get("fps") or 15.0)
    truth = pd.read_csv(run / "truth.csv")
    tc = pd.read_csv(run / "truth_camera.csv").merge(
        truth[["frame", "actor_id", "x", "y"]], on=["frame", "actor_id"])
    tc["h"] = tc.y1 - tc.y0
    params = _params(a.set)
    pd.set_option("display.width", 160)
    if a.blobs is not None:
        blobs = pd.read_csv(a.blobs, keep_default_na=False)
        blobs["frame"] = np.round(blobs.t * fps).astype(int)
        blobs["hidden"] = blobs["flags"].astype(str).str.contains("hidden")
        print(f"== 1. the edge's ground points per camera ({a.blobs}), matched within {MATCH_M} m")
        print(edge_table(blobs, tc).round(3).to_string(index=False))
        seen, found = union_recall(blobs, truth, tc)
        print(f"person-frames {len(truth)}: seen by some camera {seen:.3f}, a blob within "
              f"{MATCH_M} m from some camera {found:.3f}")
        batches: dict[int, list] = {}
        for (f, c), d in blobs.groupby(["frame", "camera"]):
            batches.setdefault(int(f), []).append((c, d[["x", "y"]].to_numpy(), d.hidden.to_numpy()))
        print("== 2. the tracker on the edge's blobs:", score(truth, track(batches, cameras, params, fps)))
    rng = np.random.default_rng(0)
    seen = tc[tc.visible == 1]
    for noise in (0.0, a.noise):
        batches = {}
        for (f, c), d in seen.groupby(["frame", "camera"]):
            xy = d[["x", "y"]].to_numpy()
            if noise > 0:
                xy = xy + rng.normal(size=xy.shape) * (noise * 60.0 / np.maximum(d.h.to_numpy(), 5))[:, None]
            batches.setdefault(int(f), []).append((c, xy, np.zeros(len(d), bool)))
        print(f"== 3. the tracker on perfect detections, noise {noise} x 60/h m:",
              score(truth, track(batches, cameras, params, fps)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
