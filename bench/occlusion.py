"""Occlusion study: cache a run's blob batches (edge once per edge variant), re-track, score
(MOTA, IDF1) and list where each person's track id breaks.

    python bench/occlusion.py RUN_DIR... [--brief] [--set name=json] [--edge occl|base]
        [--foot name=json] [--ignore-hidden] [--edge-errors]

--edge base: the edge without the hidden-foot test (foot.occluder_height_m = 0); occl: with it
(the site's foot section, overridden by --foot).
--ignore-hidden: the tracker is not told which feet were hidden.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

# bench/fusion.py would shadow the fusion package
sys.path[0] = str(Path(__file__).resolve().parents[1])

from darkpath.fusion.evaluation import evaluate  # noqa: E402
from darkpath.fusion.tracker import Tracker  # noqa: E402
from darkpath.schemas.config import fusion_params  # noqa: E402

EDGE = "occl"
IGNORE_HIDDEN = False
FOOT: dict = {}


def cache_batches(run: Path) -> Path:
    tag = "".join(f"_{k}{v}" for k, v in sorted(FOOT.items()))
    # "_st": the edge that splits stacked blobs (edge/stacked.py); "_f": the site's fusion
    # section stored nested (fusion/params.py); older caches lack them
    out = run / f"batches_{EDGE}_st_f{tag}.npz"
    if out.exists():
        return out
    from darkpath.replay import SiteReplay
    from darkpath.schemas.config import load_site

    site = load_site(run / "site.yaml")
    for cam in site.cameras.values():
        update = dict(FOOT)
        if EDGE == "base":
            update["occluder_height_m"] = 0.0
        cam.foot = type(cam.foot).model_validate({**cam.foot.model_dump(), **update})
    rep = SiteReplay(site)
    rows = []
    push = rep.tracker.push

    def spy(camera: str, seq: int, t: float, xy: np.ndarray, marker: np.ndarray | None = None,
            foot_hidden: np.ndarray | None = None, epoch: int = 0, arrival: float | None = None,
            ground_cov: np.ndarray | None = None, bbox: np.ndarray | None = None) -> bool:
        n = np.asarray(xy).shape[0]
        hid = np.zeros(n, bool) if foot_hidden is None else np.asarray(foot_hidden, bool)
        rows.append((camera, seq, t, np.asarray(xy, float).copy(), np.asarray(marker, float).copy(),
                     hid.copy()))
        return push(camera, seq, t, xy, marker, foot_hidden, epoch, arrival, ground_cov, bbox)

    rep.tracker.push = spy  # type: ignore[method-assign]
    t0 = time.perf_counter()
    rep.run(run / "replay_base")
    print(f"replay {run.name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    cams = sorted({r[0] for r in rows})
    n = np.array([r[3].shape[0] for r in rows])
    np.savez(out, cams=np.array(cams), cam=np.array([cams.index(r[0]) for r in rows]),
             seq=np.array([r[1] for r in rows]), t=np.array([r[2] for r in rows]), n=n,
             xy=np.concatenate([r[3].reshape(-1, 2) for r in rows]),
             mk=np.concatenate([r[4].reshape(-1) for r in rows]),
             hid=np.concatenate([r[5].reshape(-1) for r in rows]),
             fusion=np.array(json.dumps(dataclasses.asdict(site.fusion))))
    return out


def drive(tracker: Tracker, z, on_cycle, hidden: bool = True, push=None) -> None:
    """Feed a run's cached batches ``z`` to ``tracker`` in capture order, cycling once the
    batches of a capture time are in, as the replay does; ``on_cycle(now, table)`` after every
    cycle. ``push`` replaces tracker.push (to watch what goes in)."""
    push = push or tracker.push
    cams = [str(c) for c in z["cams"]]
    off = np.concatenate([[0], np.cumsum(z["n"])])
    t = -np.inf
    for k in range(z["t"].shape[0]):
        t_next = float(z["t"][k])
        if k and round(t_next, 3) > round(t, 3):
            on_cycle(t, tracker.cycle(t))
        t = t_next
        sl = slice(off[k], off[k + 1])
        push(cams[z["cam"][k]], int(z["seq"][k]), t, z["xy"][sl], z["mk"][sl],
             z["hid"][sl] if hidden else None)
    if np.isfinite(t):
        on_cycle(t, tracker.cycle(t))
        end = t + 2 * tracker.params.frame_s + tracker.params.feeder.max_wait_s
        on_cycle(end, tracker.cycle(end))


def track(run: Path, tracker: Tracker | None = None, **over: object) -> np.ndarray:
    z = np.load(cache_batches(run))
    if tracker is None:
        tracker = Tracker(fusion_params(json.loads(str(z["fusion"])), over))
    rows = []

    def cyc(now, tab):
        for i in np.flatnonzero(tab.reported()):
            rows.append((now, tab.ids[i], tab.mean[i, 0], tab.mean[i, 1]))

    drive(tracker, z, cyc, hidden=not IGNORE_HIDDEN)
    return np.array(rows, float).reshape(-1, 4)


def load_truth(run: Path) -> tuple[np.ndarray, dict[tuple[int, int], int]]:
    rows = []
    vis: dict[tuple[int, int], int] = {}
    with open(run / "truth.csv") as f:
        for r in csv.DictReader(f):
            rows.append((float(r["t"]), int(r["actor_id"]), float(r["x"]), float(r["y"])))
    with open(run / "truth_camera.csv") as f:
        for r in csv.DictReader(f):
            key = (int(r["frame"]), int(r["actor_id"]))
            vis[key] = vis.get(key, 0) | int(r["visible"])
    return np.array(rows), vis


def edge_errors(run: Path) -> dict:
    """Per camera and hidden flag: count and median / 90th percentile distance of each
    measurement to the nearest true person at its time (measurements within 2 m)."""
    z = np.load(cache_batches(run))
    truth, _ = load_truth(run)
    off = np.concatenate([[0], np.cumsum(z["n"])])
    times = np.unique(truth[:, 0])
    out: dict = {}
    for k in range(z["t"].shape[0]):
        xy = z["xy"][off[k]:off[k + 1]]
        if not len(xy):
            continue
        tt = times[np.argmin(np.abs(times - z["t"][k]))]
        tr = truth[truth[:, 0] == tt][:, 2:4]
        d = np.hypot(*(xy[:, None, :] - tr[None, :, :]).transpose(2, 0, 1)).min(axis=1)
        for dd, h in zip(d, z["hid"][off[k]:off[k + 1]], strict=True):
            if dd < 2.0:
                out.setdefault(f"{z['cams'][z['cam'][k]]}/{'hidden' if h else 'seen'}", []).append(dd)
    return {k: {"n": len(v), "med": round(float(np.median(v)), 3),
                "p90": round(float(np.percentile(v, 90)), 3)} for k, v in sorted(out.items())}


def analyse(run: Path, tracks: np.ndarray, label: str = "") -> dict:
    truth, vis = load_truth(run)
    m = evaluate(truth, tracks)
    fps = json.loads((run / "run.json").read_text())["fps"]
    # per truth frame, nearest reported track within 1 m (tracks sampled at the nearest time)
    tr_t = np.unique(tracks[:, 0]) if tracks.size else np.zeros(0)
    out = {"run": run.name, "label": label, "mota": round(m["mota"], 3), "idf1": round(m["idf1"], 3),
           "switches": int(m["num_switches"]), "fp": int(m["num_false_positives"]),
           "miss": int(m["num_misses"]), "ids_total": int(np.unique(tracks[:, 1]).size)}
    persons = {}
    for pid in np.unique(truth[:, 1]).astype(int):
        sel = truth[truth[:, 1] == pid]
        matched: list[int] = []
        for t, _, x, y in sel:
            j = np.searchsorted(tr_t, t)
            best = -1
            if tr_t.size:
                cand = [c for c in (j - 1, j) if 0 <= c < tr_t.size]
                c = min(cand, key=lambda c: abs(tr_t[c] - t))
                if abs(tr_t[c] - t) < 0.5 / fps:
                    rr = tracks[tracks[:, 0] == tr_t[c]]
                    d = np.hypot(rr[:, 2] - x, rr[:, 3] - y)
                    if d.size and d.min() < 1.0:
                        best = int(rr[np.argmin(d), 1])
            matched.append(best)
        ids = np.array(matched)
        frames = np.round(sel[:, 0] * fps).astype(int)
        visible = np.array([vis.get((int(f), pid), 0) for f in frames], bool)
        # gaps: runs of -1 between matched frames, and id changes
        breaks = []
        last_id: int | None = None
        last_k: int | None = None
        for k in range(len(ids)):
            if ids[k] < 0:
                continue
            if last_id is not None and last_k is not None and ids[k] != last_id:
                gap = slice(last_k + 1, k)
                breaks.append({"t": round(float(sel[last_k, 0]), 2),
                               "gap_s": round((k - last_k - 1) / fps, 2),
                               "hidden_frac": round(float(1 - visible[gap].mean())
                                                    if k - last_k > 1 else 0.0, 2),
                               "from": int(last_id), "to": int(ids[k])})
            last_id, last_k = ids[k], k
        uniq = [int(i) for i in dict.fromkeys(ids[ids >= 0])]
        persons[int(pid)] = {"ids": len(uniq), "covered": round(float((ids >= 0).mean()), 3),
                             "visible": round(float(visible.mean()), 3),
                             "matched_when_hidden": round(float((ids[~visible] >= 0).mean())
                                                          if (~visible).any() else 1.0, 3),
                             "breaks": breaks}
    out["persons"] = persons
    return out


def runs_parser() -> argparse.ArgumentParser:
    """The arguments every study script takes: run folders and ``--set`` fusion settings."""
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--set", action="append", default=[],
                    help="dotted.name=json fusion setting, e.g. gate.sigma=0.2")
    return ap


def fusion_settings(pairs: list[str]) -> dict[str, object]:
    """``--set`` values as {dotted name: value}."""
    return {k: json.loads(v) for k, v in (s.split("=", 1) for s in pairs)}


if __name__ == "__main__":
    ap = runs_parser()
    ap.add_argument("--brief", action="store_true")
    ap.add_argument("--edge", choices=("occl", "base"), default="occl")
    ap.add_argument("--ignore-hidden", action="store_true")
    ap.add_argument("--foot", action="append", default=[], help="name=value foot-section override")
    ap.add_argument("--edge-errors", action="store_true", help="print measurement errors only")
    a = ap.parse_args()
    EDGE = a.edge
    IGNORE_HIDDEN = a.ignore_hidden
    FOOT = {k: json.loads(v) for k, v in (f.split("=") for f in a.foot)}
    over = fusion_settings(a.set)
    for run in a.runs:
        if a.edge_errors:
            print(json.dumps({"run": run.name, "edge": EDGE, "errors": edge_errors(run)}))
            continue
        res = analyse(run, track(run, None, **over), json.loads((run / "run.json").read_text())["label"])
        if a.brief:
            for p in res["persons"].values():
                p["breaks"] = len(p["breaks"])
        print(json.dumps(res))
