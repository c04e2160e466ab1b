"""Training in a scene that is never empty: people walk through and one stands during the
training frames (edge/background.py's robust strided training, band upkeep, edge/ghosts.py)."""

from __future__ import annotations

import numpy as np

from darkpath.edge.background import train_w4
from darkpath.edge.pipeline import EdgeParams, EdgePipeline
from darkpath.schemas.config import BackgroundConfig

from .synth import W, floor

STANDING = (250, 60, 270, 130)


def _walkers(i: int) -> list[tuple[int, int, int, int]]:
    """Three people crossing the view at 4 px a frame, each on its own band of rows."""
    out = []
    for y0, speed, phase in ((10, 4, 0), (95, -4, 90), (175, 4, 200)):
        x = (phase + speed * i) % (W + 40) - 20
        out.append((x, y0, x + 16, y0 + 55))
    return out


def _frame(base: np.ndarray, rng: np.random.Generator, rects: list[tuple[int, int, int, int]]
           ) -> np.ndarray:
    f = base.copy()
    for x0, y0, x1, y1 in rects:
        f[max(y0, 0):y1, max(x0, 0):max(x1, 0)] = 30.0
    f += rng.normal(0, 1.0, f.shape).astype(np.float32)
    return np.clip(np.rint(f), 0, 255).astype(np.uint8)


def test_robust_training_keeps_the_band_tight_under_heavy_traffic() -> None:
    """Each pixel of a band of rows is covered in 40 % of the samples: W4's σ-based rejection
    would keep most of those samples (σ is tens of grey levels there); the MAD does not."""
    rng = np.random.default_rng(0)
    base = floor(0)
    stack = []
    for t in range(30):
        f = base.copy()
        f[80:160, :][:, (np.arange(W) + 8 * t) % 20 < 8] = 30.0
        stack.append(np.clip(np.rint(f + rng.normal(0, 1.0, f.shape)), 0, 255).astype(np.uint8))
    st = train_w4(np.stack(stack))
    spread = st.M.astype(int) - st.N
    assert np.percentile(spread[80:160], 99) < 10
    assert np.abs(st.mean[80:160] - base[80:160]).max() < 4


def test_walkers_and_a_standing_person_through_training() -> None:
    rng = np.random.default_rng(1)
    base = floor(1)
    bg = BackgroundConfig(train_frames=30, train_stride=2)
    p = EdgePipeline(EdgeParams(background=bg, fps=10.0))
    for i in range(60):
        p.process(_frame(base, rng, [*_walkers(i), STANDING]))
        # a first model from frames 1-30, fitted again from frames 1, 3, ..., 59
        assert p.state == ("running" if i >= 29 else "training")
        assert p.model.refining == (29 <= i < 58)
    i = 60
    # the standing person leaves: a ghost where he stood, removed within a few upkeeps
    x0, y0, x1, y1 = STANDING
    at_ghost = []
    found = missed = 0
    for k in range(60):
        rects = _walkers(i)
        blobs = p.process(_frame(base, rng, rects))
        i += 1
        on = [(b[0] < x1 and b[2] > x0 and b[1] < y1 and b[3] > y0) for b in blobs.bbox]
        walkers_there = any(r[0] < x1 and r[2] > x0 and r[1] < y1 and r[3] > y0 for r in rects)
        at_ghost.append(any(on) and not walkers_there)
        # every walker fully in view is found with a tight box: the band was not widened
        # (one touching the ghost before it is gone is one blob with it)
        for r in rects:
            if r[0] < 0 or r[2] > W or (k < 4 * bg.update_every and r[0] < x1 + 4
                                         and r[2] > x0 - 4 and r[1] < y1 and r[3] > y0):
                continue
            tight = any(np.abs(b - np.array(r)).max() <= 2 for b in blobs.bbox)
            found += tight
            missed += not tight
    assert p.counts["ghosts"] >= 1
    # seen as a ghost at two upkeeps in a row (walkers crossing it may delay that), then gone
    late = [k for k, g in enumerate(at_ghost) if g and k >= 4 * bg.update_every]
    assert not late, [k for k, g in enumerate(at_ghost) if g]
    assert missed <= 0.05 * (found + missed), (found, missed)
