"""Ghosts of people who stood through the background's training (edge/ghosts.py,
edge/background.py): removed where the image border cuts them, and not brought back by the
strided refit."""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.edge.pipeline import EdgeParams, EdgePipeline
from darkpath.schemas.config import BackgroundConfig

from .synth import floor

LEAVES = 40  # the stander leaves after the first fit (frame 29), before the refit (frame 58)


def _frame(base: np.ndarray, rng: np.random.Generator, rects: list[tuple[int, int, int, int]]
           ) -> np.ndarray:
    f = base.copy()
    for x0, y0, x1, y1 in rects:
        f[y0:y1, x0:x1] = 30.0
    f += rng.normal(0, 1.0, f.shape).astype(np.float32)
    return np.clip(np.rint(f), 0, 255).astype(np.uint8)


def _overlaps(b: np.ndarray, r: tuple[int, int, int, int]) -> bool:
    return bool(b[0] < r[2] and b[2] > r[0] and b[1] < r[3] and b[3] > r[1])


@pytest.mark.parametrize("standing", [(250, 0, 270, 70),  # at the far side, cut by the top row
                                      (150, 80, 170, 150)])
def test_ghost_of_a_stander_is_removed_and_stays_removed(standing: tuple[int, int, int, int]
                                                         ) -> None:
    rng = np.random.default_rng(3)
    base = floor(3)
    bg = BackgroundConfig(train_frames=30, train_stride=2)
    p = EdgePipeline(EdgeParams(background=bg, fps=10.0))
    walker = lambda i: (10 + 3 * i, 160, 26 + 3 * i, 215)  # noqa: E731
    ghost_at = []
    for i in range(130):
        rects = [walker(i)] + ([standing] if i < LEAVES else [])
        blobs = p.process(_frame(base, rng, rects))
        if i >= LEAVES:
            ghost_at.append(any(_overlaps(b, standing) for b in blobs.bbox))
        # a first model from frames 0-29, fitted again from frames 0, 2, ..., 58
        assert p.model.refining == (29 <= i < 58)
    assert p.counts["ghosts"] >= 1
    # gone within a few upkeeps of his leaving, and the refit (20 of its 30 samples saw him)
    # does not bring it back
    late = [LEAVES + k for k, g in enumerate(ghost_at) if g and k >= 3 * bg.update_every]
    assert not late, late


def test_where_a_stander_stood_the_band_is_relearned() -> None:
    """A stander whose pixels vary (he sways, his clothes shimmer) widens D where he stood;
    once his ghost is absorbed the band there is the floor's again, so a person in clothes
    near the floor's grey who then stands on the spot is found."""
    rng = np.random.default_rng(4)
    base = floor(4)
    bg = BackgroundConfig(train_frames=30, train_stride=2)
    p = EdgePipeline(EdgeParams(background=bg, fps=10.0))
    x0, y0, x1, y1 = 150, 80, 170, 150
    for _ in range(LEAVES):
        f = _frame(base, rng, [])
        f[y0:y1, x0:x1] = rng.integers(2, 18, (y1 - y0, x1 - x0))
        p.process(f)
    for _ in range(40):  # he has left: his ghost is found and absorbed
        p.process(_frame(base, rng, []))
    assert p.counts["ghosts"] >= 1
    found = 0
    person = (154, 85, 166, 145)
    for _ in range(10):
        f = _frame(base, rng, [])
        f[85:145, 154:166] = np.clip(base[85:145, 154:166] - 35, 0, 255).astype(np.uint8)
        blobs = p.process(f)
        found += any(_overlaps(b, person) and b[3] - b[1] >= 40 for b in blobs.bbox)
    assert found >= 9, found
