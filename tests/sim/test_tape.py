"""The fluttering distractor (sim/render.py's Tape) is drawn where it hangs and moves."""

from __future__ import annotations

import numpy as np

from darkpath.sim.render import CameraRenderer, Tape, floor_texture
from darkpath.sim.sites import arena


def test_tape_hangs_in_view_and_flutters() -> None:
    site = arena()
    obstacles = [b for b in site.boxes if b.kind != "scenery"]
    tex = floor_texture(site.extent, obstacles, site.markers, seed=0)
    r = CameraRenderer(site.cameras[0], site.boxes, tex, site.extent, seed=0)
    tape = Tape((3.6, 3.0, 1.2), (6.4, 3.0, 1.2))
    empty = np.zeros((0, 7))
    plain, _ = r.render(empty, [], noise_index=0)
    frames = [r.render(empty, [], noise_index=0, tape=tape, frame=k)[0] for k in range(4)]
    changed = [np.abs(f.astype(int) - plain).max(axis=2) > 60 for f in frames]
    # the tape is drawn, near where its line projects, and it is not in the same place twice
    uv, _ = r.cam.project(np.array([[5.0, 3.0, 1.1]]))
    for c in changed:
        assert 50 < c.sum() < 5000
        ys, xs = np.nonzero(c)
        assert np.hypot(xs - uv[0, 0], ys - uv[0, 1]).min() < 80
    assert (changed[0] != changed[1]).sum() > 10
