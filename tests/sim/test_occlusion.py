"""Occlusion: a person behind an obstacle is marked occluded and is not drawn."""

from __future__ import annotations

import numpy as np

from darkpath.sim.body import Appearance
from darkpath.sim.render import CameraRenderer, floor_texture
from darkpath.sim.sites import arena

INTRUDER = Appearance((150, 80, 40), (35, 35, 35), (150, 80, 40), (110, 140, 190), (25, 25, 30))


def _hidden_spot(site, cam):
    """A free spot just behind a tall box as seen from cam (on the line through its top)."""
    clear = site.clearance()
    for box in sorted((b for b in site.boxes if b.kind == "obstacle"), key=lambda b: -b.height):
        top = np.array([*box.center, box.height * 0.95])
        d = top - cam.position
        for extra in np.linspace(0.1, 0.9, 9):
            t = -cam.position[2] / d[2]
            p = cam.position + d * t
            # slide from the floor point back toward the box: just behind it
            q = box.center + (p[:2] - box.center) * extra
            rc = site.grid.world_to_cell(q)
            if site.grid.in_bounds(rc) and clear[tuple(rc)] > 0.3:
                return q
    raise AssertionError("no hidden spot found")


def test_person_behind_box_is_occluded_and_not_drawn():
    site = arena()
    obstacles = [b for b in site.boxes if b.kind != "scenery"]
    tex = floor_texture(site.extent, obstacles, site.markers)
    checked = 0
    for cam in site.cameras:
        rend = CameraRenderer(cam, site.boxes, tex, site.extent, noise_sigma=0.0, noise_bank=1)
        q = _hidden_spot(site, cam)
        hidden = np.array([[q[0], q[1], 0.0, 1, 0.0, 0.0, 1.0]])  # crouched, no shadow
        img, truth = rend.render(hidden, [INTRUDER])
        assert not truth.visible[0]
        assert truth.drawn_fraction[0] < 0.3
        x0, y0, x1, y1 = truth.bbox[0].astype(int)
        changed = np.abs(img.astype(int) - rend.bg.astype(int)).sum(2) > 30
        sil = (x1 - x0 + 1) * (y1 - y0 + 1)
        assert changed.sum() <= 0.35 * sil
        # control: the same person in the open is visible and fully drawn
        open_spot = np.array([[5.0, 6.9, 0.0, 1, 0.0, 0.0, 1.0]])
        img2, t2 = rend.render(open_spot, [INTRUDER])
        if cam.in_image(t2.foot, 5).all():
            assert t2.visible[0] and t2.drawn_fraction[0] > 0.9
            assert (np.abs(img2.astype(int) - rend.bg.astype(int)).sum(2) > 30).sum() > 50
        checked += 1
    assert checked == 2
