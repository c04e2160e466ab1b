"""False tracks on rendered runs: which reported tracks match no person, and why.

    python bench/false_tracks.py RUN_DIR... [--tag NAME] [--set name=json] [--brief]

The edge runs once per run and tag (every blob column cached in RUN/blobs_<tag>.npz, so a
changed edge needs a new tag); the tracker runs with each measurement's association recorded.
A reported track row is a false positive when the frame's assignment (Hungarian, 1 m) leaves
it unmatched. Per false track: life, cameras feeding it, distance to the nearest person,
its blobs' sizes, and whether the same camera frame held another blob that the nearest
person's track took (a split person: dy, x overlap of the two boxes).
"""

from __future__ import annotations

import dataclasses
import heapq
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

sys.path[0] = str(Path(__file__).resolve().parents[1])

from darkpath.fusion.association import Associator  # noqa: E402
from darkpath.fusion.evaluation import evaluate  # noqa: E402
from darkpath.fusion.params import TrackerParams  # noqa: E402
from darkpath.fusion.tracker import Tracker  # noqa: E402
from darkpath.schemas.config import fusion_params  # noqa: E402

COLS = ("ground_xy", "bbox", "foot_px", "area_px", "area_m2", "marker", "foot_hidden")


def edge_blobs(run: Path, tag: str) -> dict[str, np.ndarray]:
    out = run / f"blobs_{tag}_f.npz"  # "_f": the fusion section stored nested (fusion/params.py)
    if out.exists():
        return dict(np.load(out))
    import cv2

    from darkpath.edge.configure import edge_params
    from darkpath.edge.pipeline import EdgePipeline
    from darkpath.edge.sources import open_source
    from darkpath.schemas.config import load_site

    site = load_site(run / "site.yaml")
    cams = sorted(site.cameras)
    pipes = {n: EdgePipeline(edge_params(site.cameras[n], site)) for n in cams}
    srcs = {n: open_source(c.source, n, fps=c.fps, pace=False, loop=False, start_time=c.start_time)
            for n, c in site.cameras.items()}
    def frames(name, src):
        for f in src:
            yield f.capture_time, name, f

    merged = heapq.merge(*(frames(n, s) for n, s in srcs.items()), key=lambda x: (x[0], x[1]))
    head: dict[str, list] = {"cam": [], "seq": [], "t": [], "n": []}
    body: dict[str, list] = {k: [] for k in COLS}
    seqs = dict.fromkeys(cams, 0)
    t0 = time.perf_counter()
    for t, name, frame in merged:
        img = frame.image
        size = tuple(site.cameras[name].image_size)
        if (img.shape[1], img.shape[0]) != size:
            img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
        b = pipes[name].process(img)
        head["cam"].append(cams.index(name))
        head["seq"].append(seqs[name])
        head["t"].append(t)
        head["n"].append(len(b))
        for k in COLS:
            body[k].append(getattr(b, k))
        seqs[name] += 1
    for s in srcs.values():
        s.close()
    print(f"edge {run.name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    z = {k: np.asarray(v) for k, v in head.items()}
    z.update({k: np.concatenate(v) for k, v in body.items()})
    z["cams"] = np.array(cams)
    z["fusion"] = np.array(json.dumps(dataclasses.asdict(site.fusion)))
    np.savez(out, allow_pickle=True, **z)  # the default, named so **z cannot stand for it
    return z


class SpyAssociator(Associator):
    """The tracker's own associator, writing down which track each measurement went to."""

    def __init__(self, params: TrackerParams, assoc: np.ndarray, where: dict[int, int]) -> None:
        super().__init__(params.gate, params.marker)
        self.assoc, self.where = assoc, where
        self.tracker: Tracker | None = None

    def __call__(self, z: np.ndarray, marker: np.ndarray, mean: np.ndarray, vel: np.ndarray,
                 cov: np.ndarray, lag: np.ndarray, belief: np.ndarray | None,
                 zcov: np.ndarray | None = None) -> np.ndarray:
        a = super().__call__(z, marker, mean, vel, cov, lag, belief, zcov)
        k = self.where.get(id(z))
        if k is not None and self.tracker is not None:
            ids = self.tracker.store.rows.ids[self.tracker.bank.slots()]
            self.assoc[k:k + a.shape[0]] = np.where(a >= 0, ids[np.maximum(a, 0)], -1)
        return a


def track(z: dict[str, np.ndarray], over: dict) -> tuple[np.ndarray, np.ndarray]:
    """Reported rows (t, id, x, y) and, per measurement, the id it was associated with (-1:
    left over)."""
    params = fusion_params(json.loads(str(z["fusion"])), over)
    off = np.concatenate([[0], np.cumsum(z["n"])])
    assoc = np.full(off[-1], -1, np.int64)
    where: dict[int, int] = {}  # id(xy array of a buffered batch) -> offset of its batch
    spy = SpyAssociator(params, assoc, where)
    tracker = spy.tracker = Tracker(params, associator=spy)
    cams = [str(c) for c in z["cams"]]
    rows = []

    def cyc(now: float) -> None:
        tab = tracker.cycle(now)
        for i in np.flatnonzero(tab.reported()):
            rows.append((now, tab.ids[i], tab.mean[i, 0], tab.mean[i, 1]))

    t = -np.inf
    for k in range(z["t"].shape[0]):
        t_next = float(z["t"][k])
        if k and round(t_next, 3) > round(t, 3):  # one cycle per capture time, as the replay
            cyc(t)
        t = t_next
        sl = slice(off[k], off[k + 1])
        if tracker.push(cams[z["cam"][k]], int(z["seq"][k]), t, z["ground_xy"][sl], z["marker"][sl],
                        z["foot_hidden"][sl]):
            where[id(tracker.feeder.pending[-1].xy)] = int(off[k])
    if np.isfinite(t):
        cyc(t)
        cyc(t + 2 * params.frame_s + params.feeder.max_wait_s)
    return np.array(rows, float).reshape(-1, 4), assoc


def load_truth(run: Path) -> np.ndarray:
    import csv

    with open(run / "truth.csv") as f:
        return np.array([(float(r["t"]), int(r["actor_id"]), float(r["x"]), float(r["y"]))
                         for r in csv.DictReader(f)])


def false_rows(truth: np.ndarray, tracks: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Per track row: unmatched (bool) and the nearest person's id at its time."""
    times = np.unique(truth[:, 0])
    fp = np.zeros(tracks.shape[0], bool)
    near = np.full(tracks.shape[0], -1)
    dist = np.full(tracks.shape[0], np.inf)
    for tt in times:
        g = truth[truth[:, 0] == tt]
        sel = np.flatnonzero(np.abs(tracks[:, 0] - tt) <= 0.5 / fps + 1e-9)
        if not sel.size:
            continue
        # one row per track: the nearest in time (as fusion.evaluation does)
        sel = sel[np.lexsort((np.abs(tracks[sel, 0] - tt), tracks[sel, 1]))]
        sel = sel[np.r_[True, tracks[sel[1:], 1] != tracks[sel[:-1], 1]]]
        d = np.hypot(g[:, None, 2] - tracks[None, sel, 2], g[:, None, 3] - tracks[None, sel, 3])
        r, c = linear_sum_assignment(np.where(d < 1.0, d, 1e6))
        ok = d[r, c] < 1.0
        matched = set(sel[c[ok]].tolist())
        fp[sel] = [i not in matched for i in sel]
        near[sel] = g[np.argmin(d, axis=0), 1]
        dist[sel] = d.min(axis=0)
    return fp, np.column_stack([near, dist])


def analyse(run: Path, z: dict[str, np.ndarray], tracks: np.ndarray, assoc: np.ndarray) -> dict:
    truth = load_truth(run)
    fps = json.loads((run / "run.json").read_text())["fps"]
    m = evaluate(truth, tracks)
    fp, nd = false_rows(truth, tracks, fps)
    off = np.concatenate([[0], np.cumsum(z["n"])])
    bt = np.repeat(z["t"], z["n"])
    bcam = np.repeat(z["cam"], z["n"])
    bframe = np.repeat(np.arange(z["t"].shape[0]), z["n"])
    # the main track of each person: the id most often matched to it
    main = {}
    for pid in np.unique(truth[:, 1]).astype(int):
        ok = (~fp) & (nd[:, 0] == pid)
        ids, cnt = np.unique(tracks[ok, 1], return_counts=True)
        main[pid] = ids[cnt >= 0.1 * cnt.sum()].astype(int).tolist() if cnt.size else []
    false_tracks: list[dict] = []
    out = {"run": run.name, "mota": round(m["mota"], 3), "fp": int(m["num_false_positives"]),
           "miss": int(m["num_misses"]), "ids": int(np.unique(tracks[:, 1]).size),
           "false_tracks": false_tracks}
    for tid in np.unique(tracks[fp, 1]).astype(int).tolist():
        rows = fp & (tracks[:, 1] == tid)
        own = tracks[:, 1] == tid
        mine = np.flatnonzero(assoc == tid)
        pid = int(np.bincount(nd[rows, 0].astype(int) + 1).argmax() - 1)
        rec = {"id": tid, "fp_rows": int(rows.sum()), "rows": int(own.sum()),
               "t": [round(float(tracks[own, 0].min()), 2), round(float(tracks[own, 0].max()), 2)],
               "xy": np.round(tracks[rows, 2:4].mean(axis=0), 2).tolist(),
               "near_person": pid, "is_main": bool(tid in main.get(pid, [])),
               "d_person_med": round(float(np.median(nd[rows, 1])), 2),
               "meas": int(mine.size)}
        if mine.size:
            cams, cnt = np.unique(bcam[mine], return_counts=True)
            rec["cams"] = {str(z["cams"][c]): int(n) for c, n in zip(cams, cnt, strict=True)}
            rec["area_px_med"] = int(np.median(z["area_px"][mine]))
            rec["area_m2_med"] = round(float(np.median(z["area_m2"][mine])), 3)
            rec["hidden_frac"] = round(float(z["foot_hidden"][mine].mean()), 2)
            # a split: the same camera frame holds a blob the person's main track took
            split, dys, ovl, sib_area = 0, [], [], []
            for j in mine:
                f = bframe[j]
                sl = np.arange(off[f], off[f + 1])
                sib = sl[(sl != j) & np.isin(assoc[sl], main.get(pid, []))]
                if sib.size:
                    split += 1
                    s = sib[0]
                    a, b = z["bbox"][j], z["bbox"][s]
                    dys.append(int(b[1] - a[3]) if a[3] <= b[1] else int(a[1] - b[3]))
                    w = max(1, min(a[2] - a[0], b[2] - b[0]))
                    ovl.append(max(0, min(a[2], b[2]) - max(a[0], b[0])) / w)
                    sib_area.append(int(z["area_px"][s]))
            rec["with_sibling"] = round(split / mine.size, 2)
            if dys:
                rec["sib_gap_px_med"] = int(np.median(dys))  # >0: boxes apart vertically
                rec["sib_x_overlap_med"] = round(float(np.median(ovl)), 2)
                rec["sib_area_px_med"] = int(np.median(sib_area))
            rec["bbox_h_med"] = int(np.median(z["bbox"][mine, 3] - z["bbox"][mine, 1]))
            rec["bbox_w_med"] = int(np.median(z["bbox"][mine, 2] - z["bbox"][mine, 0]))
            rec["t_meas"] = [round(float(bt[mine].min()), 2), round(float(bt[mine].max()), 2)]
        false_tracks.append(rec)
    return out


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--tag", default="full")
    ap.add_argument("--set", action="append", default=[],
                    help="dotted.name=json fusion setting, e.g. gate.sigma=0.2")
    ap.add_argument("--brief", action="store_true", help="totals only")
    a = ap.parse_args()
    over = {k: json.loads(v) for k, v in (s.split("=", 1) for s in a.set)}
    for run in a.runs:
        z = edge_blobs(run, a.tag)
        tracks, assoc = track(z, over)
        res = analyse(run, z, tracks, assoc)
        if a.brief:
            res["false_tracks"] = len(res["false_tracks"])
            print(json.dumps(res))
        else:
            print(json.dumps({k: v for k, v in res.items() if k != "false_tracks"}))
            for r in res["false_tracks"]:
                print("  ", json.dumps(r))
