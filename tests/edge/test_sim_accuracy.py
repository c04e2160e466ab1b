"""Issue 4's accuracy test on simulator video: ground points within 0.25 m of the truth.

A short rendered arena run (sim.experiment.make_run, a seed not used while developing the foot
point) goes through the edge pipeline with real OpenCV decoding of the written MJPG video.
Per camera-frame, every visible person (truth_camera.csv ``visible``) must have a blob whose
ground point is within 0.25 m of the person's true ground centre, in at least 95 % of cases
over both cameras. Excluded (and counted): frames where two people's silhouettes overlap or
touch in the image (truth boxes closer than ``TOUCH_PX``: the morphology on the ×2 reduced mask
and the optics blur join silhouettes 1–4 px apart; splitting touching people is the tracker's
business, not the ground point's).

False blobs (more than 1 m from every person present) are counted in two classes: frames where
a present person is hidden (feet behind a box: the upper body above the box gives a foot point
on the box's top edge, a limit of any single-camera ground point, resolved by fusion), and
frames where everyone present is visible (split bodies, noise, shadows), which must be rare.
A shadowed floor region reported as its own blob would be a second blob near its person:
those are bounded too.
"""

from __future__ import annotations

import csv
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from darkpath.edge.pipeline import EdgeParams, EdgePipeline
from darkpath.edge.sources import open_source
from darkpath.schemas.config import CameraConfig, load_site

SEED = 4242  # not among the runs looked at while choosing the foot-point rules
# colour segmentation: in gray, a green shirt or an orange vest on grey concrete falls inside the
# band and splits the body (measured: 2-4x more false blobs than colour on unseen seeds)
CONFIG = {"background": {"color": True}}
TOUCH_PX = 4.0
HIT_M = 0.25
FALSE_M = 1.0


@dataclass
class CameraScore:
    visible: int = 0  # visible people in frames that count
    hits: int = 0
    overlap_frames: int = 0
    frames: int = 0
    false_blobs: int = 0
    false_clear: int = 0  # false blobs in frames where every present person is visible
    clear_frames: int = 0
    extra: int = 0  # visible people with a second blob within FALSE_M
    errors: list[float] = field(default_factory=list)


def _touch(a: np.ndarray, b: np.ndarray, margin: float) -> bool:
    return bool(a[0] - margin < b[2] and b[0] - margin < a[2]
                and a[1] - margin < b[3] and b[1] - margin < a[3])


def score_run(run: Path, overrides: dict[str, Any] | None = None) -> dict[str, CameraScore]:
    """The issue's measure on one run folder, per camera."""
    site = load_site(run / "site.yaml")
    truth: dict[int, dict[int, np.ndarray]] = defaultdict(dict)
    with open(run / "truth.csv") as fh:
        for r in csv.DictReader(fh):
            truth[int(r["frame"])][int(r["actor_id"])] = np.array([float(r["x"]),
                                                                   float(r["y"])])
    per_cam: dict[tuple[str, int], list[dict[str, str]]] = defaultdict(list)
    with open(run / "truth_camera.csv") as fh:
        for r in csv.DictReader(fh):
            per_cam[(r["camera"], int(r["frame"]))].append(r)
    out = {}
    for name, cam in site.cameras.items():
        section = cam.model_dump(mode="python")
        for k, v in (overrides or {}).items():
            section[k] = {**(section.get(k) or {}), **v}
        pipe = EdgePipeline(EdgeParams.from_camera(CameraConfig.model_validate(section)))
        sc = CameraScore()
        for fr in open_source(str(run / cam.source), name, fps=cam.fps):
            blobs = pipe.process(fr.image)
            if pipe.state != "running":
                continue
            sc.frames += 1
            rows = per_cam[(name, fr.index)]
            people = np.array([truth[fr.index][int(r["actor_id"])] for r in rows]).reshape(-1, 2)
            if len(blobs):
                d_all = (np.linalg.norm(blobs.ground_xy[:, None] - people[None], axis=2).min(1)
                         if len(people) else np.full(len(blobs), np.inf))
                n_false = int(np.count_nonzero(d_all > FALSE_M))
                sc.false_blobs += n_false
            else:
                n_false = 0
            if all(r["visible"] == "1" for r in rows):
                sc.clear_frames += 1
                sc.false_clear += n_false
            boxes = [np.array([float(r[k]) for k in ("x0", "y0", "x1", "y1")]) for r in rows]
            boxes = [b for b in boxes if b[2] > b[0] and b[3] > b[1]]
            if any(_touch(boxes[i], boxes[j], TOUCH_PX) for i in range(len(boxes))
                   for j in range(i + 1, len(boxes))):
                sc.overlap_frames += 1
                continue
            for r in rows:
                if r["visible"] != "1":
                    continue
                sc.visible += 1
                xy = truth[fr.index][int(r["actor_id"])]
                d = np.linalg.norm(blobs.ground_xy - xy, axis=1) if len(blobs) else np.array(
                    [np.inf])
                sc.errors.append(float(d.min()))
                sc.hits += int(d.min() <= HIT_M)
                sc.extra += int(np.count_nonzero(d <= FALSE_M) > 1)
        out[name] = sc
    return out


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from darkpath.sim.experiment import make_run
    return make_run(tmp_path_factory.mktemp("sim_accuracy") / "run", site="arena",
                    label="overt", seed=SEED, duration_s=None)


def test_ground_points_within_a_quarter_metre_on_simulator_video(sim_run: Path) -> None:
    scores = score_run(sim_run, CONFIG)
    visible = sum(s.visible for s in scores.values())
    hits = sum(s.hits for s in scores.values())
    frames = sum(s.frames for s in scores.values())
    overlap = sum(s.overlap_frames for s in scores.values())
    summary = {k: (s.hits, s.visible, s.overlap_frames, s.false_blobs, s.false_clear,
                   s.extra, round(float(np.median(s.errors)), 3)) for k, s in scores.items()}
    # the measure means something: many people seen, most frames not excluded
    assert visible >= 200, summary
    assert overlap < 0.4 * frames, summary
    assert hits / visible >= 0.95, f"hit rate {hits / visible:.3f}; {summary}"
    for s in scores.values():
        # the footprint centre, not its near edge: the median error is well inside 0.25 m
        assert np.median(s.errors) < 0.12, summary
        # blobs far from everyone, in frames where nobody is hidden: a regression bound, not a
        # goal. Measured 0-0.21 per frame on six seeds (colour); the cause is a body split by
        # clothing the colour of the floor or wall behind it (its head becomes its own blob)
        assert s.false_clear <= 0.25 * s.clear_frames, summary
        # all false blobs, occluded people included: fewer than one per two frames
        assert s.false_blobs <= 0.5 * s.frames, summary
        # no shadow (or fragment) reported as a second blob beside its person, but rarely
        assert s.extra <= 0.1 * s.visible, summary
