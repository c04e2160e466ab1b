"""The flutter band (edge/background.py): something moving in place through training, such as
barrier tape in the wind, becomes background; a person standing through training, people
walking past and an object appearing later do not."""

from __future__ import annotations

import numpy as np
import pytest

from darkpath.edge.background import BackgroundModel, train_w4
from darkpath.schemas.config import BackgroundConfig

from .synth import floor, render

TAPE = (100, 60, 112, 120)  # a strip of tape, in view a third of the time
STANDER = (200, 60, 220, 150)


def _tape_frame(base: np.ndarray, rng: np.random.Generator, k: int, tape_on: bool) -> np.ndarray:
    f = render(base, rng, rect=None, noise=1.0).astype(np.float32)
    if tape_on:
        x0, y0, x1, y1 = TAPE
        f[y0:y1, x0:x1] = 225.0 + rng.normal(0, 2.0, f[y0:y1, x0:x1].shape)
    return np.clip(f, 0, 255).astype(np.uint8)


def _flutters(k: int) -> bool:
    return k % 3 == 0  # on in one frame of three, off in the others: many short runs


@pytest.mark.parametrize("colour", [False, True])
def test_tape_moving_in_place_through_training_gets_a_flutter_band_and_stays_background(
        colour: bool) -> None:
    rng = np.random.default_rng(3)
    base = floor(3, colour)
    model = BackgroundModel(BackgroundConfig(train_frames=30, train_stride=1, color=colour),
                            fps=10.0)
    for k in range(30):
        assert model.apply(_tape_frame(base, rng, k, _flutters(k))) is None
    assert model.state == "running"
    x0, y0, x1, y1 = TAPE
    assert model.flutter_pixels >= 0.9 * (x1 - x0) * (y1 - y0)
    mask = model.flutter_mask()
    assert mask is not None
    assert (mask[y0:y1, x0:x1] > 0).mean() > 0.9
    assert np.count_nonzero(mask) < 1.1 * (x1 - x0) * (y1 - y0)  # the tape, not the floor
    for k in range(30, 60):
        fg = model.apply(_tape_frame(base, rng, k, _flutters(k)))
        assert fg is not None
        assert np.count_nonzero(fg[y0:y1, x0:x1]) < 0.02 * (x1 - x0) * (y1 - y0), k
    # a dark person walking over the tape is still foreground there
    f = _tape_frame(base, rng, 60, True)
    f[y0 + 10:y1, x0 - 4:x1 + 4] = 30
    fg = model.apply(f)
    assert fg is not None and (fg[y0 + 10:y1, x0:x1] > 0).mean() > 0.95


def test_without_the_flutter_band_the_same_tape_is_foreground() -> None:
    rng = np.random.default_rng(3)
    base = floor(3)
    model = BackgroundModel(BackgroundConfig(train_frames=30, train_stride=1,
                                             flutter_fraction=0.0), fps=10.0)
    for k in range(30):
        model.apply(_tape_frame(base, rng, k, _flutters(k)))
    assert model.flutter_pixels == 0
    x0, y0, x1, y1 = TAPE
    fg = model.apply(_tape_frame(base, rng, 30, True))
    assert fg is not None and (fg[y0:y1, x0:x1] > 0).mean() > 0.9


def test_a_person_standing_or_people_walking_through_training_get_no_flutter_band() -> None:
    rng = np.random.default_rng(4)
    base = floor(4)
    frames = []
    for k in range(40):
        f = render(base, rng, rect=STANDER if k < 15 else None, value=40.0, noise=1.0)
        # walkers of different clothing cross one band of rows, each a few frames long
        x = 20 + (k % 8) * 20
        f[170:230, x:x + 16] = 20 + 25 * (k % 7)
        frames.append(f)
    st = train_w4(np.stack(frames), flutter_fraction=0.2, flutter_runs=4)
    has = st.N2 <= st.M2
    x0, y0, x1, y1 = STANDER
    assert not has[y0:y1, x0:x1].any()  # one run, however long
    assert has[170:230].mean() < 0.01  # many runs, but no one appearance recurs
    assert has.mean() < 0.001  # sensor noise is not flutter


def test_tape_hidden_by_a_person_through_training_is_learned_once_his_ghost_is_absorbed() -> None:
    """A person stands over the tape through the whole training, then leaves: his ghost is
    absorbed (as the pipeline's ghost test does) and that region trains again from the next
    frames, flutter band included, so the tape there is background again."""
    rng = np.random.default_rng(5)
    base = floor(5)
    p = BackgroundConfig(train_frames=30, train_stride=1, update_every=1)
    model = BackgroundModel(p, fps=10.0)
    x0, y0, x1, y1 = TAPE
    person = (x0 - 10, y0 - 10, x1 + 10, y1 + 10)
    for k in range(30):
        f = _tape_frame(base, rng, k, _flutters(k))
        f[person[1]:person[3], person[0]:person[2]] = 40
        assert model.apply(f) is None
    assert model.flutter_pixels == 0  # the tape was never seen
    fg = model.apply(_tape_frame(base, rng, 30, True))
    assert fg is not None
    region = np.zeros_like(fg)
    region[person[1]:person[3], person[0]:person[2]] = 255
    model.absorb(region)  # the ghost
    tape_fg = []
    for k in range(31, 31 + 2 * p.train_frames):
        fg = model.apply(_tape_frame(base, rng, k, _flutters(k)))
        assert fg is not None
        tape_fg.append(np.count_nonzero(fg[y0:y1, x0:x1]) / ((x1 - x0) * (y1 - y0)))
    # while the region trains the tape is foreground when out (a third of the frames); after it, not
    assert max(tape_fg[:p.train_frames - 1]) > 0.9
    assert max(tape_fg[p.train_frames + 1:]) < 0.02
    assert model.flutter_pixels >= 0.9 * (x1 - x0) * (y1 - y0)
    # the floor around the tape, where the person stood, is background and has no flutter band
    mask = model.flutter_mask()
    assert mask is not None and np.count_nonzero(mask) < 1.1 * (x1 - x0) * (y1 - y0)
