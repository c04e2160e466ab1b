"""The edge on a real clip with people from the first frame: the hand-marked CAVIAR frames
(tests/data/caviar_front_people.csv, tests/data/README.md), with the documented defaults."""

from __future__ import annotations

import pytest

from darkpath.edge.pipeline import EdgeParams, EdgePipeline
from darkpath.schemas.config import BackgroundConfig

from .caviar_marks import CLIP, load_marks, score_clip

pytestmark = pytest.mark.skipif(not CLIP.exists(), reason=f"{CLIP} is absent (../shared/data)")


def test_marks_cover_twenty_frames_spread_over_the_clip() -> None:
    marks = load_marks()
    assert len(marks) == 20
    assert max(marks) - min(marks) > 250
    assert sum(len(m.box) for m in marks.values()) >= 30


def test_edge_finds_the_marked_people_with_few_false_blobs() -> None:
    p = EdgePipeline(EdgeParams(fps=25.0))
    sc = score_clip(lambda f: p.process(f).foot_px)
    assert sc.frames == 20
    assert sc.recall >= 0.9, sc.per_frame
    assert sc.false_per_frame <= 0.2, sc.per_frame


def test_a_short_training_window_learns_the_people_into_the_band() -> None:
    """One sample per frame (a 1.6 s window, people in it) against the default strided one."""
    short = EdgePipeline(EdgeParams(background=BackgroundConfig(train_stride=1), fps=25.0))
    sc = score_clip(lambda f: short.process(f).foot_px)
    default = EdgePipeline(EdgeParams(fps=25.0))
    sc2 = score_clip(lambda f: default.process(f).foot_px)
    assert sc.false_per_frame > 2 * sc2.false_per_frame + 0.2
