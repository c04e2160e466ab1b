"""The hand-marked CAVIAR people (tests/data/caviar_front_people.csv) and the edge scored on
them: recall (marked people found) and false blobs per frame."""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CLIP = ROOT.parent / "shared" / "data" / "caviar_front" / "EnterExitCrossingPaths1front.mpg"
MARKS = ROOT / "tests" / "data" / "caviar_front_people.csv"
WIDEN = 0.25  # a marked box is widened by this fraction of its size on each side to match


@dataclass
class Marked:
    box: np.ndarray  # (P, 4) x0 y0 x1 y1
    difficult: np.ndarray  # (P,) bool


def load_marks(path: Path = MARKS) -> dict[int, Marked]:
    rows: dict[int, list[tuple[list[float], bool]]] = {}
    with path.open() as fh:
        for r in csv.DictReader(fh):
            people = rows.setdefault(int(r["frame"]), [])
            if r["x0"]:
                people.append(([float(r[k]) for k in ("x0", "y0", "x1", "y1")],
                               r["difficult"] == "1"))
    return {f: Marked(np.array([p[0] for p in v], np.float64).reshape(-1, 4),
                      np.array([p[1] for p in v], bool)) for f, v in rows.items()}


@dataclass
class Score:
    people: int = 0
    found: int = 0
    false_blobs: int = 0
    frames: int = 0
    per_frame: list[tuple[int, int, int, int]] = field(default_factory=list)  # f, people, found, false

    @property
    def recall(self) -> float:
        return self.found / max(self.people, 1)

    @property
    def false_per_frame(self) -> float:
        return self.false_blobs / max(self.frames, 1)


def match_frame(foot: np.ndarray, marked: Marked) -> tuple[int, int, int]:
    """(people, found, false blobs) of one frame: each person takes the nearest unused blob
    whose foot point is inside his widened box; blobs on difficult people are not false."""
    box = marked.box
    w = (box[:, 2] - box[:, 0])[:, None]
    h = (box[:, 3] - box[:, 1])[:, None]
    fu, fv = foot[None, :, 0], foot[None, :, 1]
    inside = ((fu >= box[:, :1] - WIDEN * w) & (fu <= box[:, 2:3] + WIDEN * w)
              & (fv >= box[:, 1:2] - WIDEN * h) & (fv <= box[:, 3:4] + WIDEN * h))
    bottom = np.stack([(box[:, 0] + box[:, 2]) / 2, box[:, 3]], axis=1)
    d = np.linalg.norm(bottom[:, None] - foot[None], axis=2)
    d = np.where(inside, d, np.inf)
    used = np.zeros(foot.shape[0], bool)
    found = 0
    for i in np.argsort(d.min(axis=1) if foot.shape[0] else np.zeros(len(box))):
        if foot.shape[0] == 0:
            break
        j = int(np.argmin(np.where(used, np.inf, d[i])))
        if np.isfinite(d[i, j]) and not used[j]:
            used[j] = True
            found += int(not marked.difficult[i])
    on_difficult = inside[marked.difficult].any(axis=0) if marked.difficult.any() else \
        np.zeros(foot.shape[0], bool)
    false = int(np.count_nonzero(~used & ~on_difficult))
    return int(np.count_nonzero(~marked.difficult)), found, false


def score_clip(process: Callable[[np.ndarray], np.ndarray], marks: dict[int, Marked] | None = None,
               clip: Path = CLIP) -> Score:
    """Run ``process`` (BGR frame → (B, 2) foot pixels) over every frame of the clip in order;
    score the marked frames."""
    import cv2

    marks = marks if marks is not None else load_marks()
    cap = cv2.VideoCapture(str(clip))
    sc = Score()
    i = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        foot = process(frame)
        if i in marks:
            p, f, fa = match_frame(np.asarray(foot, np.float64).reshape(-1, 2), marks[i])
            sc.people += p
            sc.found += f
            sc.false_blobs += fa
            sc.frames += 1
            sc.per_frame.append((i, p, f, fa))
        i += 1
    cap.release()
    return sc
