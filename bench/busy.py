"""bench/busy: the edge's recall and false blobs on rendered runs, each false blob explained.

    python bench/busy.py RUN [RUN ...] [--set SECTION.NAME=VALUE] [--dump DIR]
                         [--false-csv FILE] [--camera NAME]

RUN is a `darkpath sim run` folder. Each camera's video goes through its own EdgePipeline
(the site's settings, or ``--set`` overrides of the background section); the blobs' ground
points are matched one to one within 1 m to the people the camera sees (truth_camera.csv,
visible), as bench/office_loss.py section 1 does. Every unmatched blob is put in one class:

- ghost: its box overlaps where a person stood in the first training window (the first
  train_frames × train_stride frames) and no person is in its box now;
- hidden: its box overlaps a person in view whom truth counts as not visible (mostly hidden
  behind an occluder), and its ground point is within 1 m of him: a person found (even when
  its box also overlaps someone seen: the hidden one cut from a blob of two);
- part: its box overlaps a person the camera sees now (a split part, a foot point too far);
- hidden_far: its box overlaps a person not visible, more than 1 m from him (the hidden
  foot's guess is off);
- other: anything else (tape, shadow, noise).

Prints per camera: person-frames, recall, the recall of people who have moved since frame 0
(``recall_moved``; a person standing still since the first frame, ``still_share`` of the
person-frames, is in every training sample: background to any background model), the
recall of those who have moved and are not behind a nearer person (``recall_open``: under
BEHIND of the box covered by one nearer person's box; truth's visibility rule counts only the
site's boxes as occluders), false blobs per frame and the false blobs per class per frame;
then the totals over the runs, also without the "hidden" class (those blobs are people, found
within 1 m, whom bench/office_loss.py counts as false because truth_camera.csv calls them not
visible: foot pixel behind a box, or less than half the body drawn).
``--dump`` writes the mask of every 30th frame (people seen: white boxes, red if missed);
``--false-csv`` every false blob (with its edge/pipeline.py FLAG_* bits), and beside it
(``.misses.csv``) every miss with its class (``miss_class``: unsegmented, dropped, taken,
merged, part, off, off_hidden) and prints the classes' shares; ``--camera`` runs only the
cameras named.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import pandas as pd
from office_loss import parse_setting
from scipy.optimize import linear_sum_assignment

from darkpath.edge.configure import edge_params
from darkpath.edge.pipeline import BlobArrays, EdgePipeline
from darkpath.edge.sources import open_source
from darkpath.schemas.config import load_site

MATCH_M = 1.0
CLASSES = ("ghost", "part", "hidden", "hidden_far", "other")


def _overlap(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    ix = np.clip(np.minimum(box[2], boxes[:, 2]) - np.maximum(box[0], boxes[:, 0]), 0, None)
    iy = np.clip(np.minimum(box[3], boxes[:, 3]) - np.maximum(box[1], boxes[:, 1]), 0, None)
    return ix * iy / max((box[2] - box[0]) * (box[3] - box[1]), 1)


BEHIND = 0.6  # of a person's box covered by a nearer person's box: "behind someone"


def _behind_someone(person: Any, frame_truth: pd.DataFrame) -> bool:
    """At least BEHIND of his box lies in the box of one person nearer the camera (lower foot
    in the image), whom the simulator's visibility rule (boxes only) does not count as an
    occluder."""
    nearer = frame_truth[(frame_truth.actor_id != person.actor_id)
                         & (frame_truth.foot_v > person.foot_v)]
    if not len(nearer):
        return False
    box = np.array([person.x0, person.y0, person.x1, person.y1], np.float64)
    return bool(_overlap(box, nearer[["x0", "y0", "x1", "y1"]].to_numpy(np.float64)).max()
                >= BEHIND)


MISS_CLASSES = ("unsegmented", "dropped", "taken", "merged", "part", "off", "off_hidden")
UNSEGMENTED_FILL = 0.15  # of a person's box, foreground


def miss_class(person: Any, b: BlobArrays, hit: np.ndarray, seen: pd.DataFrame,
               fg: np.ndarray) -> tuple:
    """Why a person the camera sees has no blob within 1 m: (class, his pixel height, the
    foreground fill of his box, the distance to the nearest blob's ground point, and of the
    blob over him (-1, 0, 0 if none): its height, how far his top is below its top and its
    bottom below his).

    unsegmented: under UNSEGMENTED_FILL of his box is foreground; dropped: it is, but no blob
    overlaps his box (too small, not a person, above the horizon); taken: a blob within 1 m
    went to another person; merged: the blob over him also covers another person the camera
    sees; part: the blob over him is under 0.6 of his height (a split part); off / off_hidden:
    a blob covers him but its ground point is over 1 m away (its foot seen / hidden).
    """
    x0, y0, x1, y1 = (round(v) for v in (person.x0, person.y0, person.x1, person.y1))
    h = max(y1 - y0, 1)
    roi = fg[max(y0, 0):max(y1, 0), max(x0, 0):max(x1, 0)]
    fill = float(np.count_nonzero(roi)) / max(roi.size, 1)
    dist = float(np.hypot(b.ground_xy[:, 0] - person.x, b.ground_xy[:, 1] - person.y).min()) \
        if len(b.bbox) else np.inf
    if dist <= MATCH_M:
        return "taken", h, fill, dist, -1, 0, 0
    if fill < UNSEGMENTED_FILL:
        return "unsegmented", h, fill, dist, -1, 0, 0
    box = np.array([x0, y0, x1, y1], np.float64)
    bb = b.bbox.astype(np.float64)
    ov = _overlap(box, bb) if len(bb) else np.zeros(0)
    if not (ov > 0.2).any():
        return "dropped", h, fill, dist, -1, 0, 0
    j = int(np.argmax(ov))
    shape = (int(bb[j, 3] - bb[j, 1]), int(y0 - bb[j, 1]), int(bb[j, 3] - y1))
    others = seen[(seen.actor_id != person.actor_id)][["x0", "y0", "x1", "y1"]].to_numpy()
    if len(others) and (_overlap(bb[j], others) > 0.2).any():
        return "merged", h, fill, dist, *shape
    if bb[j, 3] - bb[j, 1] < 0.6 * h:
        return "part", h, fill, dist, *shape
    return ("off_hidden" if bool(np.asarray(b.foot_hidden)[j]) else "off"), h, fill, dist, *shape


def camera_rows(run: Path, sets: list[str], dump: Path | None,
                log: list[tuple] | None = None, misses: list[tuple] | None = None,
                cameras: list[str] | None = None) -> list[dict]:
    site = load_site(run / "site.yaml")
    truth = pd.read_csv(run / "truth.csv")
    tc = pd.read_csv(run / "truth_camera.csv").merge(
        truth[["frame", "actor_id", "x", "y"]], on=["frame", "actor_id"])
    # the frame each person first stands 0.2 m from where he was at frame 0 (0: not in view
    # then): before it he is in every training sample, and no background model can see him
    moved: dict[int, int] = {}
    for a, d in truth.sort_values("frame").groupby("actor_id"):
        if d.frame.iloc[0] != 0:
            continue
        away = np.hypot(d.x - d.x.iloc[0], d.y - d.y.iloc[0]).to_numpy() > 0.2
        moved[int(a)] = int(d.frame.to_numpy()[np.argmax(away)]) if away.any() else 1 << 30
    out = []
    for name, cam in site.cameras.items():
        if cameras and name not in cameras:
            continue
        params = edge_params(cam, site)
        for s in sets:
            section, field, v = parse_setting(s, params)
            params.__dict__[section] = getattr(params, section).model_copy(update={field: v})
        pipe = EdgePipeline(params)
        bgp = params.background
        window = bgp.train_frames * bgp.train_stride
        g = tc[tc.camera == name]
        early = g[(g.frame < window) & (g.visible == 1)][["x0", "y0", "x1", "y1"]].to_numpy()
        by_frame = {f: d for f, d in g.groupby("frame")}
        tp = fn = tp_s = fn_s = tp_o = pf_o = 0
        false = dict.fromkeys(CLASSES, 0)
        frames = 0
        for fr in open_source(cam.source, name, fps=cam.fps, pace=False, loop=False):
            b = pipe.process(fr.image)
            f = fr.index
            if pipe.state != "running":
                continue
            frames += 1
            d = by_frame.get(f, g.iloc[:0])
            seen = d[d.visible == 1]
            matched = np.zeros(len(b.bbox), bool)
            hit = np.zeros(len(seen), bool)
            if len(seen) and len(b.bbox):
                D = np.hypot(seen.x.to_numpy()[:, None] - b.ground_xy[None, :, 0],
                             seen.y.to_numpy()[:, None] - b.ground_xy[None, :, 1])
                r, c = linear_sum_assignment(D)
                ok = D[r, c] <= MATCH_M
                matched[c[ok]] = True
                hit[r[ok]] = True
            ids = seen.actor_id.to_numpy()
            still = np.array([f < moved.get(int(a), 0) for a in ids], bool)
            tp += int(hit.sum())
            fn += int((~hit).sum())
            tp_s += int((hit & still).sum())
            fn_s += int((~hit & still).sum())
            behind = np.array([_behind_someone(r, d) for r in seen.itertuples()], bool)
            open_ = ~still & ~behind
            tp_o += int((hit & open_).sum())
            pf_o += int(open_.sum())
            if misses is not None and pipe.foreground is not None:
                misses.extend((run.name, name, f, int(a), *miss_class(r, b, hit, seen, pipe.foreground))
                              for k, (a, r) in enumerate(zip(ids, seen.itertuples(), strict=True))
                              if not hit[k])
            now = seen[["x0", "y0", "x1", "y1"]].to_numpy()
            u = d[d.visible == 0]
            unseen = u[["x0", "y0", "x1", "y1"]].to_numpy()
            kinds: dict[int, str] = {}
            for i in map(int, np.flatnonzero(~matched)):
                box = b.bbox[i].astype(np.float64)
                over_unseen = _overlap(box, unseen) > 0.2 if len(unseen) else np.zeros(0, bool)
                near_unseen = over_unseen & (np.hypot(u.x.to_numpy() - b.ground_xy[i, 0],
                                                      u.y.to_numpy() - b.ground_xy[i, 1]) <= MATCH_M)
                if near_unseen.any():
                    kinds[i] = "hidden"
                elif len(now) and _overlap(box, now).max() > 0.2:
                    kinds[i] = "part"
                elif over_unseen.any():
                    kinds[i] = "hidden_far"
                elif len(early) and _overlap(box, early).max() > 0.3:
                    kinds[i] = "ghost"
                else:
                    kinds[i] = "other"
                false[kinds[i]] += 1
                if log is not None:
                    log.append((run.name, name, f, kinds[i], *b.bbox[i], int(b.area_px[i]),
                                bool(np.asarray(b.foot_hidden)[i]), int(pipe.last_flags[i])))
            fg = pipe.foreground
            if dump is not None and f % 30 == 0 and fg is not None:
                dump.mkdir(parents=True, exist_ok=True)
                img = cv2.cvtColor(fr.image, cv2.COLOR_GRAY2BGR) if fr.image.ndim == 2 else fr.image.copy()
                img[fg > 0] = (0.5 * img[fg > 0] + (0, 0, 127)).astype(np.uint8)
                for (x0, y0, x1, y1), ok in zip(now, hit, strict=True):  # the people seen
                    cv2.rectangle(img, (int(x0), int(y0)), (int(x1), int(y1)),
                                  (255, 255, 255) if ok else (0, 0, 255), 1)
                for j, (x0, y0, x1, y1) in enumerate(b.bbox):
                    cv2.rectangle(img, (int(x0), int(y0)), (int(x1), int(y1)),
                                  (0, 255, 0) if matched[j] else (255, 0, 255), 1)
                    if j in kinds:
                        cv2.putText(img, kinds[j][0], (int(x0), int(y1) + 10), 0, 0.4,
                                    (255, 255, 0), 1)
                cv2.imwrite(str(dump / f"{run.name}_{name}_{f:04d}.png"), img)
        nf = max(frames, 1)
        out.append({"run": run.name, "camera": name, "person_frames": tp + fn,
                    "recall": tp / max(tp + fn, 1),
                    "recall_moved": (tp - tp_s) / max(tp + fn - tp_s - fn_s, 1),
                    "still_share": (tp_s + fn_s) / max(tp + fn, 1), "false/frame": sum(false.values()) / nf,
                    **{c: false[c] / nf for c in CLASSES}, "frames": frames, "tp": tp,
                    "recall_open": tp_o / max(pf_o, 1),
                    "tp_m": tp - tp_s, "pf_m": tp + fn - tp_s - fn_s, "tp_o": tp_o, "pf_o": pf_o,
                    **{f"n_{c}": false[c] for c in CLASSES}})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.NAME=VALUE")
    ap.add_argument("--dump", type=Path, default=None)
    ap.add_argument("--false-csv", type=Path, default=None, help="every false blob, one a line")
    ap.add_argument("--camera", action="append", default=[], help="only these cameras")
    a = ap.parse_args()
    log: list[tuple] | None = [] if a.false_csv else None
    misses: list[tuple] | None = [] if a.false_csv else None
    rows = [r for run in a.runs for r in camera_rows(run, a.set, a.dump, log, misses, a.camera)]
    if a.false_csv is not None and misses is not None:
        m = pd.DataFrame(misses, columns=["run", "camera", "frame", "actor_id", "class", "h",
                                          "fill", "dist", "blob_h", "top_gap", "foot_gap"])
        m.to_csv(a.false_csv.with_suffix(".misses.csv"), index=False)
        print("misses by class (share):", "  ".join(
            f"{c} {v:.3f}" for c, v in m["class"].value_counts(normalize=True).items()))
    if a.false_csv is not None and log is not None:
        pd.DataFrame(log, columns=["run", "camera", "frame", "class", "x0", "y0", "x1", "y1",
                                   "area_px", "hidden", "flags"]).to_csv(a.false_csv, index=False)
    df = pd.DataFrame(rows)
    pd.set_option("display.width", 160)
    cols = ["run", "camera", "person_frames", "recall", "recall_moved", "recall_open",
            "still_share", "false/frame", *CLASSES]
    print(df[cols].round(3).to_string(index=False))
    pf, tp, fr = df.person_frames.sum(), df.tp.sum(), df.frames.sum()
    n = {c: df[f"n_{c}"].sum() / max(fr, 1) for c in CLASSES}
    print(f"all: recall {tp / max(pf, 1):.3f} "
          f"(moved since frame 0: {df.tp_m.sum() / max(df.pf_m.sum(), 1):.3f}; and not "
          f"{BEHIND:.0%} behind a nearer person: {df.tp_o.sum() / max(df.pf_o.sum(), 1):.3f})  "
          f"false/frame {sum(n.values()):.3f} "
          f"(without hidden: {sum(n.values()) - n['hidden']:.3f})  "
          + "  ".join(f"{c} {v:.3f}" for c, v in n.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
